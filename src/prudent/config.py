"""Typed configs: dataclasses with a documented field each, YAML presets and `key=value` overrides.

Every component has one config dataclass whose fields are declared with `param(default, doc)`,
optionally with bounds (`ge`, `gt`, `le`, `lt`). `from_dict` builds a config from plain data (a
YAML preset, a resolved `config.yaml`, `--set a.b=value` overrides parsed by `parse_overrides`)
and checks every key and type. `validate` is the one place a config's values are checked: every
number finite (unless a field allows inf), within its field's bounds, and the config's own
`check()` for relations between fields (elites <= samples). Configs call it from
`__post_init__`, so a config built in Python, from YAML or from `--set` meets the same checks.
Unknown keys, wrong types and values out of range raise `ConfigError` naming the field, the
valid keys, the expected type or the range.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import operator
import re
import types
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

from prudent.errors import ConfigError, choices_message

C = TypeVar("C")


BOUNDS = {"ge": (operator.ge, ">="), "gt": (operator.gt, ">"), "le": (operator.le, "<="), "lt": (operator.lt, "<")}


def param(
    default: Any,
    doc: str,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    allow_inf: bool = False,
) -> Any:
    """A config field with its default value, a one-line doc and optional bounds: a number (or
    each number of a tuple) must be >= ge, > gt, <= le and < lt. Numbers must be finite unless
    `allow_inf`; NaN never passes."""
    bounds = {k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt)) if v is not None}
    metadata = {"doc": doc, "bounds": bounds, "allow_inf": allow_inf}
    if isinstance(default, (dict, list)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=metadata)
    if dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: dataclasses.replace(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def bounds_text(f: dataclasses.Field) -> str:
    """`>= 1, <= 10` for a field with bounds, else ``."""
    return ", ".join(f"{BOUNDS[k][1]} {v:g}" for k, v in f.metadata.get("bounds", {}).items())


def _check_number(name: str, value: Any, f: dataclasses.Field) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return
    if isinstance(value, float) and (math.isnan(value) or (math.isinf(value) and not f.metadata.get("allow_inf"))):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    for key, bound in f.metadata.get("bounds", {}).items():
        op, text = BOUNDS[key]
        if not op(value, bound):
            raise ConfigError(f"{name} must be {text} {bound:g}, got {value!r}")


def validate(cfg: Any) -> None:
    """Check every field of the config dataclass `cfg` against its bounds (see `param`), then the
    relations of `cfg.check()` if it has one. Nested configs are validated when they are built."""
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        for i, item in enumerate(value if isinstance(value, tuple) else (value,)):
            _check_number(f"{f.name}[{i}]" if isinstance(value, tuple) else f.name, item, f)
    check = getattr(cfg, "check", None)
    if check is not None:
        check()


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1)


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _int_at_least(text, 0)


def _int_at_least(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
    return value


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> doc string of a config dataclass."""
    return {f.name: f.metadata.get("doc", "") for f in dataclasses.fields(cls)}


def _type_name(tp: Any) -> str:
    if get_origin(tp) is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if get_origin(tp) in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in get_args(tp))
    if tp is type(None):
        return "null"
    return getattr(tp, "__name__", str(tp))


_SCALARS: dict[type, str] = {bool: "a bool (true/false)", int: "an int", float: "a float", str: "a string"}


def _non_finite(text: str) -> bool:
    """Whether `text` spells a NaN or an infinity (`nan`, `-inf`, `Infinity`), which YAML reads as text."""
    try:
        return not math.isfinite(float(text))
    except ValueError:
        return False


def _coerce_scalar(value: Any, tp: type, where: str) -> Any:
    ok = isinstance(value, tp) and not (tp in (int, float) and isinstance(value, bool))
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)  # lossless: 1 -> 1.0
    if tp is float and isinstance(value, str) and _non_finite(value):
        return float(value)  # `nan`, `inf`: `validate` names the field and says it must be finite
    if not ok:
        raise ConfigError(f"{where}: expected {_SCALARS[tp]}, got {value!r}")
    return value


def _coerce_union(value: Any, tp: Any, where: str) -> Any:
    for arg in get_args(tp):
        try:
            return coerce(value, arg, where)
        except ConfigError:
            continue
    raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")


def _coerce_tuple(value: Any, tp: Any, where: str) -> tuple:
    args = get_args(tp)
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{where}: expected a list, got {value!r}")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
    return tuple(coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))


def _coerce_literal(value: Any, tp: Any, where: str) -> Any:
    if value not in get_args(tp):
        raise ConfigError(f"{where}: {value!r} is not one of {_type_name(tp)}")
    return value


def _coerce_dict(value: Any, tp: Any, where: str) -> dict:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {value!r}")
    return dict(value)


_BY_ORIGIN = {
    Literal: _coerce_literal,
    Union: _coerce_union,
    types.UnionType: _coerce_union,
    tuple: _coerce_tuple,
    dict: _coerce_dict,
}


def coerce(value: Any, tp: Any, where: str) -> Any:
    """Check `value` against the annotation `tp`, converting only where lossless (int -> float)."""
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping of {tp.__name__} fields, got {value!r}")
        return from_dict(tp, value, where=where)
    if tp is Any:
        return value
    if tp is type(None):
        if value is not None:
            raise ConfigError(f"{where}: expected null, got {value!r}")
        return None
    if tp in _SCALARS:
        return _coerce_scalar(value, tp, where)
    handler = _BY_ORIGIN.get(get_origin(tp) or tp)
    if handler is None:
        raise ConfigError(f"{where}: unsupported config type {tp!r}")  # pragma: no cover
    return handler(value, tp, where)


def from_dict(cls: type[C], data: Mapping[str, Any], where: str = "config") -> C:
    """Build the config dataclass `cls` from `data`, checking every key and type."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key, value in data.items():
        if key not in hints or key not in names:
            raise ConfigError(f"{where}: " + choices_message("key", str(key), names))
        f = fields[key]
        if isinstance(value, Mapping) and f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
            if dataclasses.is_dataclass(default):  # a nested config: the given keys over the field's default
                value = merge(to_dict(default), value)
        kwargs[key] = coerce(value, hints[key], f"{where}.{key}")
    try:
        cfg = cls(**kwargs)
        validate(cfg)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: {err}") from None
    return cfg


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain-data form of a config (tuples as lists), as written to `config.yaml`."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(cfg)


def merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """Recursive dict merge; `update` wins."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


class _Loader(yaml.SafeLoader):
    """YAML with YAML 1.2's floats: `1e-3` is a number (YAML 1.1 reads it as a string)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
        |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """`["agent.kappa_lr=0.5", "seed=3"]` -> nested dict; values parsed as YAML scalars. A later
    mapping merges into an earlier one (`a.b=1` then `a={c: 2}`: both kept); a scalar and a
    mapping at one key are a conflict."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key:
            raise ConfigError(f"override {item!r} has an empty key")
        try:
            value = yaml.load(raw, Loader=_Loader) if raw.strip() else ""
        except yaml.YAMLError as err:
            raise ConfigError(f"override {item!r}: cannot parse value: {err}") from None
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r} conflicts with another override")
        old = node.get(parts[-1])
        if isinstance(old, dict) and isinstance(value, dict):
            value = merge(old, value)
        elif isinstance(old, dict) or (parts[-1] in node and isinstance(value, dict)):
            raise ConfigError(f"override {item!r} conflicts with another override of {key!r}")
        node[parts[-1]] = value
    return out


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; a missing file or a file that is not a mapping is a `ConfigError`."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path} is a directory, not a config file")
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_Loader)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: malformed YAML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def describe(cls: type, prefix: str = "") -> list[tuple[str, str, str]]:
    """(dotted key, default, doc) for every field, nested configs expanded."""
    rows = []
    default = cls()
    for f in dataclasses.fields(cls):
        value = getattr(default, f.name)
        if dataclasses.is_dataclass(value):
            rows.extend(describe(type(value), prefix=f"{prefix}{f.name}."))
        else:
            doc = f.metadata.get("doc", "")
            rows.append((f"{prefix}{f.name}", repr(value), f"{doc} ({bounds_text(f)})" if bounds_text(f) else doc))
    return rows
