"""What every configuration module shares: the error type and the raw-YAML check.

A config class validates itself with ``validate(prefix)``, raising
:class:`ConfigError` whose message starts with the key's path
(``robot.buses[1].nodes: ...``). :func:`check_schema` walks the raw YAML
against a dataclass schema before Drake's ``yaml_load_typed`` reads it, so an
unknown key or a value of the wrong type is reported with its path too.

This module imports no system and no other config module, so that any of
them can import it.
"""

import dataclasses
import math
import typing
from typing import Union

import yaml


class ConfigError(ValueError):
    """A configuration that cannot be used; each problem names its key.

    ``problems`` holds one message per problem found; the error's text is
    them, one a line."""

    def __init__(self, *problems: str):
        super().__init__("\n".join(problems))
        self.problems = list(problems)


class _Tagged:
    """A tag on a scalar or a sequence (``robot: !Sim``): Drake needs a
    mapping after a tag; kept so that check_schema can name the key."""

    def __init__(self, tag: str, value):
        self.tag, self.value = tag, value


class TaggedLoader(yaml.SafeLoader):
    """Reads tags such as !Sim into ``{"_tag": "Sim", ...}`` for checking, and
    refuses a mapping that names a key twice (PyYAML, and so Drake's loader,
    would keep the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, (str, int, float, bool)) or key is None:
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key '{key}' is given twice", key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _construct_tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        return {"_tag": suffix, **loader.construct_mapping(node, deep=True)}
    value = loader.construct_sequence(node, deep=True) if isinstance(node, yaml.SequenceNode) else node.value
    return _Tagged(suffix, value)


TaggedLoader.add_multi_constructor("!", _construct_tagged)


def _shown(data) -> str:
    return "nothing" if data is None else f"'{data}'"


def _type_name(t) -> str:
    return getattr(t, "__name__", str(t))


_REFUSED = object()


def convert_scalar(value, schema):
    """``value`` (as PyYAML read it) as the scalar type ``schema`` by the rules
    of Drake's ``yaml_load_typed``, or ``_REFUSED``: ints widen to float, a
    float without fraction narrows to int, strings are parsed by Python's
    ``float``/``int`` (so ``1e6``, ``inf``, ``1_000`` are numbers, quoted or
    not) and only 'true'/'false' become bools."""
    kind = type(value)
    if kind is schema:
        return value
    if kind is int and schema is float:
        return float(value)
    if kind is float and schema is int and value.is_integer():
        return int(value)
    if kind is str and schema in (float, int):
        try:
            return schema(value)
        except ValueError:
            return _REFUSED
    if kind is str and schema is bool and value in ("true", "false"):
        return value == "true"
    return _REFUSED


_EXPECTED = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def check_schema(data, schema, path: str = "") -> None:
    """Walks raw YAML data against a dataclass schema; raises ConfigError with
    the key path of the first unknown key or value of the wrong type. What it
    accepts, Drake's ``yaml_load_typed`` accepts; it refuses one thing Drake
    takes: a string where a list is expected (Drake reads its characters as
    the items: ``"12"`` as ``[1.0, 2.0]``)."""
    where = path or "<top level>"
    if isinstance(data, _Tagged):
        raise ConfigError(f"{where}: a tag (!{data.tag}) must be followed by a mapping, "
                          f"e.g. !{data.tag} {{}}, got '{data.value}'")
    origin = typing.get_origin(schema)
    if origin is Union:
        options = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None and type(None) in typing.get_args(schema):
            return
        # As in Drake: an untagged value is the first alternative.
        if isinstance(data, dict) and "_tag" in data:
            match = [o for o in options if _type_name(o) == data["_tag"]]
            if not match:
                names = ", ".join("!" + _type_name(o) for o in options)
                raise ConfigError(f"{where}: unknown type !{data['_tag']}; expected one of {names}")
            return check_schema({k: v for k, v in data.items() if k != "_tag"}, match[0], path)
        return check_schema(data, options[0], path)
    if dataclasses.is_dataclass(schema):
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping of {_type_name(schema)} keys ({{}} for the defaults), "
                              f"got {_shown(data)}")
        if "_tag" in data:
            raise ConfigError(f"{where}: takes no tag (!{data['_tag']}); it is always {_type_name(schema)}")
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if not isinstance(key, str) or key not in hints:
                known = ", ".join(hints)
                raise ConfigError(f"{path + '.' if path else ''}{key}: unknown key (known here: {known})")
            check_schema(value, hints[key], f"{path + '.' if path else ''}{key}")
        return
    if origin is list:
        if not isinstance(data, list):
            raise ConfigError(f"{where}: expected a list, got {_shown(data)}")
        (item,) = typing.get_args(schema) or (typing.Any,)
        for i, value in enumerate(data):
            check_schema(value, item, f"{path}[{i}]")
        return
    if schema in _EXPECTED:
        if isinstance(data, (dict, list)) or convert_scalar(data, schema) is _REFUSED:
            hint = " (quote it to make it a string)" if schema is str and data is not None else ""
            raise ConfigError(f"{where}: expected {_EXPECTED[schema]}, got {_shown(data)}{hint}")


def nonfinite(obj, path: str = "") -> list[str]:
    """One message for each number in the dataclass tree ``obj`` that is NaN
    or infinite: no key of a configuration takes one."""
    if dataclasses.is_dataclass(obj):
        return [m for f in dataclasses.fields(obj)
                for m in nonfinite(getattr(obj, f.name), f"{path}.{f.name}" if path else f.name)]
    if isinstance(obj, list):
        return [m for i, v in enumerate(obj) for m in nonfinite(v, f"{path}[{i}]")]
    if isinstance(obj, float) and not math.isfinite(obj):
        return [f"{path}: must be a finite number, got {obj}"]
    return []


def read_yaml(text: str, source: str):
    """The raw YAML of ``text``, tags as ``_tag`` keys; raises ConfigError naming ``source``."""
    try:
        return yaml.load(text, Loader=TaggedLoader)
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {e}") from None
    except RecursionError:
        raise ConfigError(f"{source}: not valid YAML: nested too deeply") from None


def read_checked(text: str, source: str, schema):
    """The raw YAML of ``text`` checked against ``schema``; raises ConfigError
    naming ``source`` and the key."""
    raw = read_yaml(text, source)
    if isinstance(raw, dict):
        # As Drake's loader does: top-level keys starting with '_' are private
        # (anchors to be referred to elsewhere in the file).
        raw = {k: v for k, v in raw.items() if not (isinstance(k, str) and k.startswith("_"))}
    try:
        check_schema(raw, schema)
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None
    return raw


def positive(section, prefix: str, keys) -> None:
    """Raises ConfigError for the first of ``keys`` of ``section`` that is not > 0."""
    for key in keys:
        value = getattr(section, key)
        if not value > 0:
            raise ConfigError(f"{prefix}.{key}: must be > 0, got {value}")
