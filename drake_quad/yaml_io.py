"""Typed YAML loading with error messages that name the file and the offending key.

`pydrake.common.yaml.yaml_load_typed` does the loading (it rejects unknown keys); this module
first walks the raw document against the dataclass schema so that a typo is reported with its
full key path ("simulation.integratr") and the keys that would have been accepted.
"""

import dataclasses
import pathlib
import types
import typing

import yaml
from pydrake.common.yaml import yaml_load_typed


def _unwrap_optional(tp):
    """Returns T for Optional[T] / T | None, else tp itself."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _check_keys(data, schema, key_path, describe):
    """Raises `describe(message)` for the first key in `data` unknown to dataclass `schema`,
    or the first scalar of the wrong type."""
    unwrapped = _unwrap_optional(schema)
    if unwrapped is not schema and data is None:
        return
    schema = unwrapped
    if dataclasses.is_dataclass(schema):
        if data is None:
            return
        if not isinstance(data, dict):
            raise describe(f"'{key_path or '<top level>'}' must be a mapping of keys, "
                           f"got {type(data).__name__} {data!r}")
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if key not in hints:
                where = f"{key_path}.{key}" if key_path else str(key)
                known = ", ".join(sorted(hints))
                raise describe(f"unknown key '{where}' (known keys here: {known})")
            _check_keys(value, hints[key], f"{key_path}.{key}" if key_path else key, describe)
    elif typing.get_origin(schema) is list:
        if not isinstance(data, list):
            raise describe(f"'{key_path}' must be a list, got {data!r}")
        (item_type,) = typing.get_args(schema) or (None,)
        for i, item in enumerate(data):
            _check_keys(item, item_type, f"{key_path}[{i}]", describe)
    elif schema is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise describe(f"'{key_path}' must be a number, got {data!r}")
        if data != data or data in (float("inf"), float("-inf")):
            raise describe(f"'{key_path}' must be finite, got {data!r}")
    elif schema is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise describe(f"'{key_path}' must be an integer, got {data!r}")
    elif schema is bool:
        if not isinstance(data, bool):
            raise describe(f"'{key_path}' must be true or false, got {data!r}")
    elif schema is str:
        if not isinstance(data, str):
            raise describe(f"'{key_path}' must be a string, got {data!r}")


def load_typed_yaml(path, schema, error_type, defaults=None, prepare=None):
    """Loads `path` into an instance of dataclass `schema`.

    Args:
      path: the YAML file.
      schema: a dataclass type; nested dataclasses, lists and Optional fields are allowed.
      error_type: exception class raised (with the file name in the message) on any problem.
      defaults: an instance whose values fill keys the file omits (default: schema()).
      prepare: optional function of the parsed document returning the document to load (for
        a key with a shorthand form, such as a scenario's `vehicle: crazyflie`); it raises
        error_type itself on a bad value.

    Raises:
      error_type: unreadable or empty file, YAML syntax error (with its line), unknown key
        (with its full path), or a value of the wrong type.
    """
    path = pathlib.Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise error_type(f"{path}: cannot read file: {e.strerror or e}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e)
        raise error_type(f"{path}: {where}YAML syntax error: {problem}") from None
    if data is None:
        raise error_type(f"{path}: the file is empty")

    def describe(message):
        return error_type(f"{path}: {message}")

    if prepare is not None:
        prepared = prepare(data)
        if prepared is not data:
            data = prepared
            text = yaml.safe_dump(data)
    _check_keys(data, schema, "", describe)
    try:
        return yaml_load_typed(schema=schema, data=text,
                               defaults=defaults if defaults is not None else schema())
    except Exception as e:  # yaml_load_typed raises RuntimeError/ValueError/TypeError.
        raise error_type(f"{path}: {e}") from None
