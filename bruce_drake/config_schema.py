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
import typing
from typing import Union

import yaml


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the key."""


class TaggedLoader(yaml.SafeLoader):
    """Reads tags such as !Sim into ``{"_tag": "Sim", ...}`` for checking."""


def _construct_tagged(loader, suffix, node):
    data = loader.construct_mapping(node, deep=True) if isinstance(node, yaml.MappingNode) else {}
    return {"_tag": suffix, **data}


TaggedLoader.add_multi_constructor("!", _construct_tagged)


def _type_name(t) -> str:
    return getattr(t, "__name__", str(t))


def check_schema(data, schema, path: str = "") -> None:
    """Walks raw YAML data against a dataclass schema; raises ConfigError with
    the key path of the first unknown key or value of the wrong type."""
    where = path or "<top level>"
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
        if data is None:
            return
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping of {_type_name(schema)} keys, got '{data}'")
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if key == "_tag":
                continue
            if key not in hints:
                known = ", ".join(hints)
                raise ConfigError(f"{path + '.' if path else ''}{key}: unknown key (known here: {known})")
            check_schema(value, hints[key], f"{path + '.' if path else ''}{key}")
        return
    if origin is list:
        if not isinstance(data, list):
            raise ConfigError(f"{where}: expected a list, got '{data}'")
        (item,) = typing.get_args(schema) or (typing.Any,)
        for i, value in enumerate(data):
            check_schema(value, item, f"{path}[{i}]")
        return
    if schema is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise ConfigError(f"{where}: expected a number, got '{data}'")
    elif schema is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise ConfigError(f"{where}: expected an integer, got '{data}'")
    elif schema is bool:
        if not isinstance(data, bool):
            raise ConfigError(f"{where}: expected true or false, got '{data}'")
    elif schema is str:
        if not isinstance(data, str):
            raise ConfigError(f"{where}: expected a string, got '{data}'")


def read_yaml(text: str, source: str):
    """The raw YAML of ``text``, tags as ``_tag`` keys; raises ConfigError naming ``source``."""
    try:
        return yaml.load(text, Loader=TaggedLoader)
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {e}") from None


def read_checked(text: str, source: str, schema):
    """The raw YAML of ``text`` checked against ``schema``; raises ConfigError
    naming ``source`` and the key."""
    raw = read_yaml(text, source)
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
