"""Configuration mechanics: frozen dataclasses, YAML files and dotted command-line overrides.

Every stage owns one frozen dataclass with units in its field names; a command composes them
into one run config. `merge(cfg, yaml_file, ["gp.iterations_initial=100", ...])` returns a new
config, and `to_dict(cfg)` is what gets written beside every result.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Any, Iterable, TypeVar

import yaml

from .errors import ConfigError

C = TypeVar("C")


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain nested dicts (tuples become lists), ready for JSON or YAML."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value

    return plain(cfg)


def _coerce(value: Any, annotation: Any, key: str) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is Any:
        return value
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except ConfigError:
                continue
        raise ConfigError(f"config key {key!r}: cannot interpret {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"config key {key!r}: {value!r} is not one of {list(args)}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key {key!r}: expected a list, got {value!r}")
        inner = args[0] if args else Any
        return tuple(_coerce(v, inner, key) for v in value)
    if annotation is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"config key {key!r}: expected true or false, got {value!r}")
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key {key!r}: expected an integer, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, str):  # YAML 1.1 reads 1e-5 (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key {key!r}: expected a number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {key!r}: expected a string, got {value!r}")
        return value
    return value


def apply(cfg: C, updates: dict[str, Any], prefix: str = "") -> C:
    """A copy of `cfg` with nested `updates` applied; unknown keys raise `ConfigError`."""
    if not isinstance(updates, dict):
        raise ConfigError(f"config section {prefix.rstrip('.') or '<root>'!r} must be a mapping")
    hints = typing.get_type_hints(type(cfg))
    fields = {f.name for f in dataclasses.fields(cfg)}
    changes: dict[str, Any] = {}
    for name, value in updates.items():
        key = f"{prefix}{name}"
        if name not in fields:
            raise ConfigError(f"unknown config key {key!r}; valid here: {', '.join(sorted(fields))}")
        current = getattr(cfg, name)
        if dataclasses.is_dataclass(current):
            changes[name] = apply(current, value, prefix=f"{key}.")
        else:
            changes[name] = _coerce(value, hints[name], key)
    try:
        return dataclasses.replace(cfg, **changes)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"config {prefix.rstrip('.') or '<root>'}: {exc}") from None


def parse_overrides(pairs: Iterable[str]) -> dict[str, Any]:
    """Turn ["gp.iterations=10", "sensor.radius_m=2.5"] into a nested dict; values are YAML."""
    nested: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {pair!r} is not of the form key=value")
        try:
            value = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            value = raw
        node = nested
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {pair!r} conflicts with another override")
        node[parts[-1]] = value
    return nested


def load_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping; a missing, malformed or non-mapping file raises `ConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config {path} is not UTF-8 text (byte {exc.start})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"malformed YAML in {path}{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config {path} must be a mapping of sections")
    return data


def merge(cfg: C, config_file: Path | None = None, overrides: Iterable[str] = ()) -> C:
    """`cfg` updated by a YAML file, then by dotted `key=value` overrides."""
    if config_file is not None:
        cfg = apply(cfg, load_yaml(config_file))
    return apply(cfg, parse_overrides(overrides))


def _leaves(updates: dict[str, Any], prefix: str = "") -> set[str]:
    keys: set[str] = set()
    for name, value in updates.items():
        key = f"{prefix}{name}"
        keys |= _leaves(value, f"{key}.") if isinstance(value, dict) else {key}
    return keys


def given_keys(config_file: Path | None = None, overrides: Iterable[str] = ()) -> set[str]:
    """The dotted keys a YAML file and the overrides set (each leaf, e.g. "gp.iterations_initial")."""
    keys = _leaves(load_yaml(config_file)) if config_file is not None else set()
    return keys | _leaves(parse_overrides(overrides))


def refuse_ineffective(given: Iterable[str], rules: dict[str, str]) -> None:
    """Raise `ConfigError` naming the first key of `given` that a rule says has no effect.

    `rules` maps a dotted key, or a section ending in ".", to why setting it would change nothing."""
    for key in sorted(given):
        for rule, why in rules.items():
            if key == rule or (rule.endswith(".") and key.startswith(rule)):
                raise ConfigError(f"config key {key!r} has no effect {why}")
