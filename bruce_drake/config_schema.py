"""What every configuration module shares: the error type, the rules and the raw-YAML check.

A config class validates itself with ``validate(prefix)``: it states one
rule per key on a :class:`Rules` of its section and ends with
``rules.done()``, which raises one :class:`ConfigError` listing every
problem of the section (its nested sections' too), each starting with the
key's path (``robot.buses[1].nodes: ...``), then the rule, then the value.
:func:`check_schema` walks the raw YAML against a dataclass schema before
Drake's ``yaml_load_typed`` reads it, so that every unknown key and every
value of the wrong type is reported with its path too.

This module imports no system and no other config module, so that any of
them can import it.
"""

import dataclasses
import math
import typing
from typing import Union

import yaml

# A controller ticks at most this fast: the BRUCE-CAN cycle (a command and
# ten replies on a 1 Mbit/s bus) takes a few hundred microseconds.
MAX_CONTROL_RATE_HZ = 2000.0
# Positions in the world: the scene (ground, board) is a few metres.
SCENE_EXTENT = 10.0  # m
# A torque limit per motor: far above either variant's (10.5 N m peak at the output).
MAX_MOTOR_TORQUE = 50.0  # N m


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
    """Walks raw YAML data against a dataclass schema; raises one ConfigError
    naming the path of every unknown key and every value of the wrong type.
    What it accepts, Drake's ``yaml_load_typed`` accepts; it refuses one
    thing Drake takes: a string where a list is expected (Drake reads its
    characters as the items: ``"12"`` as ``[1.0, 2.0]``)."""
    problems = schema_problems(data, schema, path)
    if problems:
        raise ConfigError(*problems)


def schema_problems(data, schema, path: str = "") -> list[str]:
    """The messages of :func:`check_schema`, one per problem (a value of the
    wrong type is one problem: what lies below it is not looked at)."""
    out: list[str] = []
    _walk_schema(data, schema, path, out)
    return out


def _walk_schema(data, schema, path: str, out: list[str]) -> None:
    where = path or "<top level>"
    if isinstance(data, _Tagged):
        out.append(f"{where}: a tag (!{data.tag}) must be followed by a mapping, e.g. !{data.tag} {{}}, "
                   f"got '{data.value}'")
        return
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
                out.append(f"{where}: unknown type !{data['_tag']}; expected one of {names}")
                return
            _walk_schema({k: v for k, v in data.items() if k != "_tag"}, match[0], path, out)
            return
        _walk_schema(data, options[0], path, out)
        return
    if dataclasses.is_dataclass(schema):
        if not isinstance(data, dict):
            out.append(f"{where}: expected a mapping of {_type_name(schema)} keys ({{}} for the defaults), "
                       f"got {_shown(data)}")
            return
        if "_tag" in data:
            out.append(f"{where}: takes no tag (!{data['_tag']}); it is always {_type_name(schema)}")
            return
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if not isinstance(key, str) or key not in hints:
                out.append(f"{path + '.' if path else ''}{key}: unknown key (known here: {', '.join(hints)})")
            else:
                _walk_schema(value, hints[key], f"{path + '.' if path else ''}{key}", out)
        return
    if origin is list:
        if not isinstance(data, list):
            out.append(f"{where}: expected a list, got {_shown(data)}")
            return
        (item,) = typing.get_args(schema) or (typing.Any,)
        for i, value in enumerate(data):
            _walk_schema(value, item, f"{path}[{i}]", out)
        return
    if schema in _EXPECTED:
        if isinstance(data, (dict, list)) or convert_scalar(data, schema) is _REFUSED:
            hint = " (quote it to make it a string)" if schema is str and data is not None else ""
            out.append(f"{where}: expected {_EXPECTED[schema]}, got {_shown(data)}{hint}")


def schema_valid_part(data, schema):
    """What of the raw YAML ``data`` passes :func:`check_schema`, as a YAML
    document (tags restored): every unknown key and every value of the
    wrong type left out (a list with a bad item: the whole list, so that
    the items' indices stay those of the file), or None when nothing of it
    does. Loading it shows the problems of the values that are left."""
    part = _valid_part(data, schema)
    if part is _REFUSED:
        return None
    return yaml.dump(part, Dumper=_TagDumper, default_flow_style=False, sort_keys=False)


class _TaggedMapping(dict):
    def __init__(self, tag: str, items: dict):
        super().__init__(items)
        self.tag = tag


class _TagDumper(yaml.SafeDumper):
    pass


_TagDumper.add_representer(_TaggedMapping, lambda dumper, m: dumper.represent_mapping("!" + m.tag, dict(m)))


def _valid_part(data, schema):
    """``data`` without what check_schema refuses in it (a mapping keeps its
    good keys), tags restored; or _REFUSED."""
    if not schema_problems(data, schema):
        return _with_tags(data)
    target = _mapping_schema(data, schema)
    if target is None:
        return _REFUSED
    hints = typing.get_type_hints(target)
    kept = {}
    for key, value in data.items():
        if isinstance(key, str) and key in hints:
            part = _valid_part(value, hints[key])
            if part is not _REFUSED:
                kept[key] = part
    return _TaggedMapping(data["_tag"], kept) if "_tag" in data else kept


def _mapping_schema(data, schema):
    """The dataclass the mapping ``data`` is read as (by its tag in a
    union), or None when ``data`` cannot be one."""
    if not isinstance(data, dict):
        return None
    if typing.get_origin(schema) is Union:
        options = [a for a in typing.get_args(schema) if a is not type(None)]
        tag = data.get("_tag")
        match = [o for o in options if _type_name(o) == tag] if tag else options[:1]
        return match[0] if match and dataclasses.is_dataclass(match[0]) else None
    return schema if dataclasses.is_dataclass(schema) and "_tag" not in data else None


def _with_tags(value):
    if isinstance(value, dict):
        items = {k: _with_tags(v) for k, v in value.items() if k != "_tag"}
        return _TaggedMapping(value["_tag"], items) if "_tag" in value else items
    if isinstance(value, list):
        return [_with_tags(v) for v in value]
    return value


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


def read_config_file(path, what: str) -> str:
    """The text of the ``what`` file at ``path`` ('scenario', 'sweep', ...);
    raises ConfigError when it is missing or cannot be read as text."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} file not found: {path}")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot be read ({e})") from None


def read_yaml(text: str, source: str):
    """The raw YAML of ``text``, tags as ``_tag`` keys; raises ConfigError naming ``source``."""
    try:
        return yaml.load(text, Loader=TaggedLoader)
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {e}") from None
    except RecursionError:
        raise ConfigError(f"{source}: not valid YAML: nested too deeply") from None


def read_private_stripped(raw):
    """``raw`` without its private top-level keys: as Drake's loader does,
    keys starting with '_' are anchors to be referred to elsewhere in the file."""
    if isinstance(raw, dict):
        return {k: v for k, v in raw.items() if not (isinstance(k, str) and k.startswith("_"))}
    return raw


def read_checked(text: str, source: str, schema):
    """The raw YAML of ``text`` checked against ``schema``; raises ConfigError
    naming ``source`` and the key."""
    raw = read_private_stripped(read_yaml(text, source))
    try:
        check_schema(raw, schema)
    except ConfigError as e:
        raise ConfigError(*(f"{source}: {p}" for p in e.problems)) from None
    return raw


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _holds_sections(value) -> bool:
    return dataclasses.is_dataclass(value) or (isinstance(value, list) and any(map(dataclasses.is_dataclass, value)))


class Rules:
    """The rules of one configuration section and the problems they find.

    Made on a section (a config dataclass) and the path of its key; every
    number among the section's own keys (not its nested sections') is first
    checked finite. Each rule names a key; a key that has failed one rule is
    not checked again (a NaN is not also reported out of range), and
    :meth:`ok` lets a rule that combines keys skip when one of them has
    failed. :meth:`section` and :meth:`each` run the ``validate`` of nested
    sections, collecting their problems. :meth:`done` raises one
    :class:`ConfigError` with them all.

    Messages read ``<path>: <what is allowed>, got <value>``.
    """

    def __init__(self, section, prefix: str = ""):
        self._of, self.prefix = section, prefix
        self.problems: list[str] = []
        self._failed: set[str] = set()
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            if not _holds_sections(value):
                for message in nonfinite(value, self.path(f.name)):
                    self.problems.append(message)
                    self._failed.add(f.name)

    def path(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, message: str) -> None:
        """Records a problem of ``key`` (``message``: what is allowed, and the value)."""
        self.problems.append(f"{self.path(key)}: {message}")
        self._failed.add(key.split(".")[0].split("[")[0])

    def ok(self, *keys: str) -> bool:
        """Whether none of ``keys`` has failed a rule (so far)."""
        return not self._failed.intersection(keys)

    def _value(self, key):
        return getattr(self._of, key)

    def range(self, key: str, lo=None, hi=None, *, lo_open: bool = False, hi_open: bool = False,
              unit: str = "", what: str = "") -> None:
        """``key`` (a number, or each of a list of numbers; None: unset, not
        checked) within [lo, hi]; either bound may be open or absent."""
        if not self.ok(key):
            return
        value = self._value(key)
        if value is None:
            return
        items = list(enumerate(value)) if isinstance(value, list) else [(None, value)]
        for i, v in items:
            inside = (lo is None or (v > lo if lo_open else v >= lo)) and (hi is None or (v < hi if hi_open else v <= hi))
            if not inside:
                self.fail(key if i is None else f"{key}[{i}]",
                          f"must be {_interval(lo, hi, lo_open, hi_open)}{' ' + unit if unit else ''}"
                          f"{f' ({what})' if what else ''}, got {v}")
                return

    def positive(self, *keys: str, unit: str = "", what: str = "") -> None:
        for key in keys:
            self.range(key, 0, lo_open=True, unit=unit, what=what)

    def nonnegative(self, *keys: str, unit: str = "", what: str = "") -> None:
        for key in keys:
            self.range(key, 0, unit=unit, what=what)

    def gain(self, *keys: str) -> None:
        """A gain or a weight: >= 0 (a negative one pushes away from its target)."""
        self.nonnegative(*keys, what="a gain")

    def one_of(self, key: str, options) -> None:
        value = self._value(key)
        if self.ok(key) and value not in options:
            names = [f"'{o}'" if isinstance(o, str) else str(o) for o in options]
            self.fail(key, f"expected {', '.join(names[:-1])} or {names[-1]}, got {value!r}")

    def length(self, key: str, n: int, what: str = "") -> None:
        value = self._value(key)
        if self.ok(key) and value is not None and len(value) != n:
            self.fail(key, f"expected {n} values{f' ({what})' if what else ''}, got {len(value)}: {value}")

    def require(self, condition: bool, key: str, message: str) -> None:
        """A rule of its own: ``message`` for ``key`` unless ``condition``."""
        if self.ok(key) and not condition:
            self.fail(key, message)

    def section(self, key: str, *args) -> None:
        """The nested section ``key``'s own ``validate(path, *args)``."""
        value = self._value(key)
        if value is not None and self.ok(key):
            self.run(key, lambda: value.validate(self.path(key), *args))

    def each(self, key: str, *args) -> None:
        """``validate(path[i], *args)`` of every section in the list ``key``."""
        for i, item in enumerate(self._value(key)):
            self.run(key, lambda i=i, item=item: item.validate(f"{self.path(key)}[{i}]", *args))

    def run(self, key: str, check) -> None:
        """``check()``, its ConfigError's problems recorded under ``key``."""
        try:
            check()
        except ConfigError as e:
            self.problems += e.problems
            self._failed.add(key)

    def done(self) -> None:
        if self.problems:
            raise ConfigError(*self.problems)


def _interval(lo, hi, lo_open: bool, hi_open: bool) -> str:
    lo_text, hi_text = (f"{b:g}" if isinstance(b, float) else str(b) for b in (lo, hi))
    if hi is None:
        return f"{'>' if lo_open else '>='} {lo_text}"
    if lo is None:
        return f"{'<' if hi_open else '<='} {hi_text}"
    return f"in {'(' if lo_open else '['}{lo_text}, {hi_text}{')' if hi_open else ']'}"
