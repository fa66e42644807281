"""Typed configs: dataclasses with documented defaults, loaded from YAML.

Every config in vrdemo is a dataclass whose field docstrings (the `doc` metadata)
are the one place its defaults are documented; `vrdemo config --show` and
docs/config.md are generated from them. Unknown keys are errors, not silently
ignored, so a typo in a YAML file is caught at load time.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import yaml

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


class ConfigError(ValueError):
    """A config file or value is invalid; the message names the source and the key."""


def field(default: Any = dataclasses.MISSING, *, doc: str, factory: Any = None) -> Any:
    """A dataclass field carrying its documentation."""
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata={"doc": doc})
    return dataclasses.field(default=default, metadata={"doc": doc})


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value {value!r}")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        item = args[0] if args else Any
        out = [_coerce(item, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        vt = args[1] if len(args) == 2 else Any
        return {k: _coerce(vt, v, f"{where}.{k}") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):  # YAML's .inf and .nan
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def as_config(cls: type[T], value: T | dict | None, where: str = "config") -> T:
    """`value` as a `cls`: its defaults for None, built and checked from a mapping, itself otherwise."""
    if value is None:
        return cls()
    if isinstance(value, dict):
        return from_dict(cls, value, where)
    return value


def from_dict(cls: type[T], data: dict, where: str = "config") -> T:
    """Build dataclass `cls` from a mapping, checking names and types."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}")
    kwargs = {k: _coerce(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        try:
            validate()
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return obj


def to_dict(obj: Any) -> Any:
    """A plain, YAML-serialisable copy of a config."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def load_yaml(cls: type[T], path: str | Path, section: str | None = None) -> T:
    """Load `cls` from a YAML file (optionally one top-level section of it)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    if section is not None:
        data = data.get(section, {}) or {}
    return from_dict(cls, data, str(path) + (f":{section}" if section else ""))


def replace(obj: T, **changes: Any) -> T:
    """dataclasses.replace that re-runs validation."""
    new = dataclasses.replace(obj, **changes)
    validate = getattr(new, "validate", None)
    if validate is not None:
        validate()
    return new


def describe(cls: type, prefix: str = "") -> list[tuple[str, str, str]]:
    """(key, default, doc) rows for every field, nested dataclasses flattened."""
    rows = []
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        tp = typing.get_type_hints(cls)[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            rows.extend(describe(tp, key + "."))
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = "(required)"
        rows.append((key, repr(to_dict(default)), f.metadata.get("doc", "")))
    return rows


def parse_value(tp: Any, text: str, where: str) -> Any:
    """A command-line string as a value of type `tp`: scalars by the type (3e-4 is a float, false a bool), lists and mappings as YAML."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if type(None) in typing.get_args(tp) and text.strip().lower() in ("null", "none", "~"):
            return None
        errors = []
        for arg in args:
            try:
                return parse_value(arg, text, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value {text!r}")
    words = {
        "true": True,
        "yes": True,
        "on": True,
        "1": True,
        "false": False,
        "no": False,
        "off": False,
        "0": False,
    }
    try:
        if tp is bool:
            return words[text.strip().lower()]
        if tp is int:
            return int(text)
        if tp is float:
            return _coerce(float, float(text), where)
    except (KeyError, ValueError):
        kind = {bool: "true or false", int: "an integer", float: "a number"}[tp]
        raise ConfigError(f"{where}: expected {kind}, got {text!r}") from None
    if tp is str:
        return text
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: not valid YAML: {exc}") from None
    return _coerce(tp, value, where)


def validate_all(obj: Any, where: str | None = None) -> None:
    """Run the `validate` of every config in the tree, innermost first, as loading does.

    With `where`, a refusal names its section's place as `from_dict` names it (config.ppo: ...)."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            validate_all(value, None if where is None else f"{where}.{f.name}")
    validate = getattr(obj, "validate", None)
    if validate is not None:
        try:
            validate()
        except ConfigError as exc:
            if where is None:
                raise
            raise ConfigError(f"{where}: {exc}") from None


def override(obj: T, key: str, value: Any, where: str | None = None) -> T:
    """A copy of config `obj` with the field at dotted `key` set to `value`, then validated whole.

    A string is parsed by the field's type (`parse_value`); any other value is checked against it.
    An unknown key or a bad value is a ConfigError naming `where` (default: the key).
    """
    where = where or key
    new = copy.deepcopy(obj)
    _set_field(new, key, value, where, parse=True)
    try:
        validate_all(new)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return new


def with_values(obj: T, changes: dict[str, Any], where: str = "config") -> T:
    """A copy of config `obj` with each dotted key of `changes` set to its value as a YAML file
    gives it (checked against the field's type, a string never parsed), then validated whole;
    each refusal names the place below `where` as loading the changed file would
    (config.ppo.learning_rate: expected a number, ...)."""
    new = copy.deepcopy(obj)
    for key, value in changes.items():
        _set_field(new, key, value, f"{where}.{key}", parse=False)
    validate_all(new, where)
    return new


def value_at(obj: Any, key: str) -> Any:
    """The value of the field at dotted `key` of config `obj`."""
    target, name = _field_of(obj, key, key)
    return getattr(target, name)


def close_keys(name: str, names: list[str]) -> list[str]:
    """The known names nearest a mistyped one (a refusal's "did you mean")."""
    return difflib.get_close_matches(name, names, n=3)


def _set_field(obj: Any, key: str, value: Any, where: str, parse: bool) -> None:
    target, name = _field_of(obj, key, where)
    tp = typing.get_type_hints(type(target))[name]
    if dataclasses.is_dataclass(tp):
        keys = ", ".join(f.name for f in dataclasses.fields(tp))
        raise ConfigError(f"{where}: {key} is a section; set one of its keys ({keys})")
    setattr(
        target,
        name,
        parse_value(tp, value, where) if parse and isinstance(value, str) else _coerce(tp, value, where),
    )


def _field_of(obj: Any, key: str, where: str) -> tuple[Any, str]:
    """The config holding dotted `key`'s field, and the field's name."""
    *sections, name = key.split(".")
    target = obj
    for depth, section in enumerate(sections):
        target = _field_value(target, section, ".".join(sections[:depth]), where)
        if not dataclasses.is_dataclass(target):
            raise ConfigError(
                f"{where}: {'.'.join(sections[: depth + 1])} is a value, not a section with keys"
            )
    _field_value(target, name, ".".join(sections), where)
    return target, name


def _field_value(obj: Any, name: str, section: str, where: str) -> Any:
    names = [f.name for f in dataclasses.fields(obj)]
    if name not in names:
        near = close_keys(name, names)
        hint = f"did you mean {', '.join(near)}? " if near else ""
        place = f"under {section}" if section else "at the top level"
        raise ConfigError(
            f"{where}: unknown key {(section + '.' if section else '') + name!r}; {hint}the keys {place}: {', '.join(names)}"
        )
    return getattr(obj, name)


def apply_overrides(obj: T, overrides: list[tuple] | tuple = ()) -> T:
    """`override` for each (key, value) or (key, value, where) in order, each checked as it is applied."""
    for key, value, *where in overrides:
        obj = override(obj, key, value, where[0] if where else f"{key}={value}")
    return obj


def load_config(cls: type[T], path: str | Path | None = None, overrides: list[tuple] | tuple = ()) -> T:
    """`cls` from a YAML file (or its defaults), with overrides applied."""
    return apply_overrides(load_yaml(cls, path) if path else cls(), overrides)


def reference_markdown(cls: type) -> str:
    """A markdown table of a config's keys, defaults and meanings (the form docs/*.md and docs/config.md use)."""
    lines = ["| key | default | meaning |", "|---|---|---|"]
    lines += [f"| `{key}` | `{default}` | {doc} |" for key, default, doc in describe(cls)]
    return "\n".join(lines)
