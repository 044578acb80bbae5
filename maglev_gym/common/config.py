"""Typed YAML configs: ``yaml.safe_load`` into dataclasses that reject unknown keys and wrong
types with one clear message naming the file and the field."""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from maglev_gym.common.errors import UserInputError, quote
from maglev_gym.common.files import UnsafeFileError, read_limited
from maglev_gym.common.validate import finite_float

T = TypeVar("T")


class ConfigError(UserInputError):
    """A configuration file or mapping is malformed; the message names the source and field."""


MAX_YAML_BYTES = 1_000_000
"""The largest config file read (1 MB): a bigger one is refused before parsing."""


class _AliasError(yaml.YAMLError):
    """An alias in a config file (``_Loader`` refuses them)."""

    def __init__(self, anchor: str, line: int) -> None:
        super().__init__(f"line {line}: alias *{anchor} (anchors and aliases are not allowed in "
                         "config files)")


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses aliases (``*name``): no billion-laughs expansion."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        """Compose the next node; an alias raises ``_AliasError``."""
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _AliasError(event.anchor, event.start_mark.line + 1)
        return super().compose_node(parent, index)


def load_yaml(path: str | Path, root: str | Path | None = None) -> dict[str, Any]:
    """Read a YAML mapping, raising ConfigError (naming the file) if it is not a regular file
    (inside ``root``, if given), unreadable, over ``MAX_YAML_BYTES``, malformed, nested too
    deeply, using aliases, or not a mapping."""
    path = Path(path)
    try:  # a regular file only (a FIFO or a device is refused before anything is read)
        raw = read_limited(path, MAX_YAML_BYTES, "config file", root)
    except UnsafeFileError as exc:
        raise ConfigError(str(exc)) from None
    try:
        data = yaml.load(raw.decode(), Loader=_Loader)  # _Loader is a SafeLoader
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text") from None
    except _AliasError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply for a config file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: malformed YAML{where}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


_FLOAT_HINT = (" (a YAML float needs a dot and a signed exponent: write 1.0e+6 or 1000000.0, "
               "not 1e6 or 1.0e6)")


def _looks_numeric(value: Any) -> bool:
    """True for a string Python reads as a number but YAML 1.1 does not (``1e6``)."""
    if not isinstance(value, str):
        return False
    try:
        float(value)
    except ValueError:
        return False
    return True


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against the annotation ``tp``; ints are accepted for floats."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:  # Optional[X]: X's own error names the problem
            return _coerce(value, options[0], where)
        for arg in options:
            try:
                return _coerce(value, arg, where)
            except ConfigError:
                pass
        raise ConfigError(f"{where}: expected {' or '.join(_type_name(a) for a in args)}, "
                          f"got {quote(value)}")
    if tp is type(None):
        if value is None:
            return None
        raise ConfigError(f"{where}: expected null, got {quote(value)}")
    if origin is typing.Literal:
        if value in args:
            return value
        raise ConfigError(f"{where}: expected one of {list(args)}, got {quote(value)}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {quote(value)}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{where}: expected {len(args)} items, got {quote(value)}")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else Any
        seq = [_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(seq) if origin is tuple else seq
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {quote(value)}")
        vt = args[1] if args else Any
        return {k: _coerce(v, vt, f"{where}.{k}") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {quote(value)}"
                              + (_FLOAT_HINT if _looks_numeric(value) else ""))
        number = finite_float(value)  # None for NaN, the infinities and ints like 10**400
        if number is None:
            raise ConfigError(f"{where}: expected a finite number, got {quote(value)}")
        return number
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {quote(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {quote(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {quote(value)}")
        return value
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise ConfigError(f"{where}: expected {tp.__name__}, got {quote(value)}")
    return value


def from_dict(cls: type[T], data: Any, source: str) -> T:
    """Build dataclass ``cls`` from a mapping; ``source`` (a file name) prefixes every error.

    Unknown keys, missing required keys and wrong types raise ConfigError naming the field.
    Run ``__post_init__`` validation of the dataclass too (its ValueError is re-raised with the
    source prefixed).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping, got {quote(data)}")
    hints = typing.get_type_hints(cls)
    flds = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(flds))
    if unknown:
        raise ConfigError(f"{source}: unknown field(s) {unknown}; allowed: {sorted(flds)}")
    kwargs = {}
    for name, f in flds.items():
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{source}: missing required field '{name}'")
            continue
        kwargs[name] = _coerce(data[name], hints[name], f"{source}: field '{name}'")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{source}: {exc}") from None
