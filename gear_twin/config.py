"""Presets: TOML files in configs/ that override frozen settings dataclasses.

A preset file has one table per stage, named after the settings it overrides, e.g.::

    [recon]            # gear.recon.ReconSettings
    iterations = 300
    [em]               # gear.em.EMSettings
    ...

``load_preset("fast")`` reads configs/fast.toml (or any path); ``apply_overrides(settings, table)``
returns a new dataclass with those fields replaced (types coerced, unknown keys are errors);
``parse_set(["em.iterations=200"])`` turns CLI ``--set`` flags into the same nested dict.
"""
from __future__ import annotations

import dataclasses
import os
import tomllib
import types
import typing

CONFIG_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")


def preset_path(name_or_path: str) -> str:
    """Resolve 'fast' -> configs/fast.toml; a path is returned as is."""
    if os.path.isfile(name_or_path):
        return name_or_path
    path = os.path.join(CONFIG_DIR, f"{name_or_path}.toml")
    if not os.path.isfile(path):
        avail = sorted(f[:-5] for f in os.listdir(CONFIG_DIR) if f.endswith(".toml")) if os.path.isdir(CONFIG_DIR) else []
        raise FileNotFoundError(f"unknown preset {name_or_path!r}: not a file and not one of {avail}")
    return path


def load_preset(name_or_path: str) -> dict[str, dict]:
    """Nested dict {section: {field: value}} from a preset TOML."""
    with open(preset_path(name_or_path), "rb") as f:
        return tomllib.load(f)


def parse_set(items: typing.Iterable[str]) -> dict[str, dict]:
    """['em.iterations=200', 'export.coacd.threshold=0.05'] -> {'em': {'iterations': '200'}, 'export':
    {'coacd': {'threshold': '0.05'}}}: a dotted path into the nested settings (values stay strings, coerced
    by ``apply_overrides``)."""
    out: dict[str, dict] = {}
    for item in items:
        key, sep, value = item.partition("=")
        path = [p.strip() for p in key.strip().split(".")]
        if not sep or len(path) < 2 or not all(path):
            raise ValueError(f"--set expects section.field=value (or section.sub.field=value), got {item!r}")
        node = out
        for name in path[:-1]:
            node = node.setdefault(name, {})
            if not isinstance(node, dict):
                raise ValueError(f"--set {item!r}: {name!r} is a field, not a section")
        node[path[-1]] = value.strip()
    return out


def merge(*tables: dict) -> dict:
    """Later tables win, field by field, at every depth (a sub-table merges into a sub-table)."""
    out: dict = {}
    for t in tables:
        for k, v in t.items():
            out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _coerce(value, tp):
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:  # Optional[X] and X | None
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value in (None, "none", "None", "null"):
            return None
        return _coerce(value, args[0])
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ValueError(f"{value!r} not one of {typing.get_args(tp)}")
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            value = [v for v in value.strip("[]()").split(",") if v.strip()]
        args = typing.get_args(tp)
        elem = args[0] if args else str
        return tuple(_coerce(v, elem) for v in value) if origin is tuple else [_coerce(v, elem) for v in value]
    if tp is bool:
        if isinstance(value, str):
            if value.lower() in ("1", "true", "yes", "on"):
                return True
            if value.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(f"not a boolean: {value!r}")
        return bool(value)
    if tp in (int, float, str):
        return tp(value)
    return value


def apply_overrides(settings, table: dict | None):
    """A copy of frozen dataclass ``settings`` with ``table``'s fields replaced (types coerced). A field that
    is itself a settings dataclass takes a sub-table (``[export.coacd]`` in TOML); a dotted key
    ('coacd.threshold') is the same as the sub-table. Unknown fields raise, naming the known ones."""
    if not table:
        return settings
    table = merge(*({k: v} if "." not in k else _nest(k, v) for k, v in table.items()))
    hints = typing.get_type_hints(type(settings))
    names = {f.name for f in dataclasses.fields(settings)}
    unknown = sorted(set(table) - names)
    if unknown:
        raise ValueError(f"{type(settings).__name__} has no field(s) {unknown}; fields: {sorted(names)}")
    changes = {}
    for k, v in table.items():
        current = getattr(settings, k)
        try:
            if dataclasses.is_dataclass(current) and isinstance(v, dict):
                changes[k] = apply_overrides(current, v)
            elif dataclasses.is_dataclass(current):
                raise ValueError(f"is a section ({type(current).__name__}); set one of its fields, e.g. "
                                 f"{k}.{dataclasses.fields(current)[0].name}=...")
            else:
                changes[k] = _coerce(v, hints[k])
        except (TypeError, ValueError) as e:
            raise ValueError(f"{type(settings).__name__}.{k}: {e}") from e
    return dataclasses.replace(settings, **changes)


def _nest(dotted: str, value) -> dict:
    """'a.b.c', v -> {'a': {'b': {'c': v}}}."""
    out = value
    for name in reversed(dotted.split(".")):
        out = {name: out}
    return out


def settings_dict(settings) -> dict:
    """JSON-able dict of a settings dataclass (for saving the effective settings with a result)."""
    return dataclasses.asdict(settings)


def section_settings(cls, section: str, preset: str | None, sets: typing.Iterable[str] | None, command: str):
    """Settings ``cls()`` of one section from a preset's table ``[section]`` and ``--set section.x=v`` flags,
    for a command that takes only that section (``command`` names it in the error)."""
    over = parse_set(sets or [])
    other = sorted(set(over) - {section})
    if other:
        raise ValueError(f"gear-twin {command} only takes --set {section}.<field>=...; got sections {other}")
    table = merge(load_preset(preset) if preset else {}, over).get(section, {})
    return apply_overrides(cls(), table)
