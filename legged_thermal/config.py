"""Configuration as data: frozen dataclasses give the schema, TOML files and ``--set`` override them.

A config is built in layers, each a nested mapping merged over the previous one:

1. the dataclass defaults,
2. zero or more TOML files (read with :mod:`tomllib`), e.g. a task file,
3. command-line overrides ``a.b.c=VALUE`` where VALUE is parsed as a TOML value
   (``--set env.num_envs=64``, ``--set 'rewards.termination.weight=-100.0'``, ``--set run.name=test``;
   a VALUE that is not valid TOML is taken as a string).

The merged mapping is then converted back into the dataclasses by :func:`from_dict`, which rejects
unknown keys and wrong types with an error naming the full key path and the closest valid key.

Fields whose value is a table of registered terms (reward terms, randomisation terms) carry a
registry in their metadata: ``field(default_factory=..., metadata={"registry": REWARD_TERMS})``. Each
key of such a table must be a registered name, and its value is parsed with the ``Params`` dataclass of
the registered class.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar, get_args, get_origin

from legged_thermal.errors import InputError
from legged_thermal.registry import Registry, closest

C = TypeVar("C")


class ConfigError(InputError):
    """A config key or value that does not fit the schema."""


class FieldValueError(InputError):
    """A dataclass field whose value is of the right type but out of its range (see :func:`check_fields`)."""

    def __init__(self, owner: str, name: str, value: Any, expected: str) -> None:
        super().__init__(f"{owner}.{name} = {value!r}: expected {expected}")
        self.name, self.value, self.expected = name, value, expected


def check_fields(
    obj: Any,
    *,
    positive: Sequence[str] = (),
    non_negative: Sequence[str] = (),
    fraction: Sequence[str] = (),
    ordered: Sequence[str] = (),
) -> None:
    """Check the ranges of a dataclass's fields, for its ``__post_init__``; NaN fails every check.

    Args:
        obj: The dataclass instance.
        positive: Fields that must be > 0 (for integers: >= 1).
        non_negative: Fields that must be >= 0.
        fraction: Fields that must lie in [0, 1].
        ordered: ``(min, max)`` fields with min <= max.

    Raises:
        FieldValueError: The first field out of range; :func:`from_dict` turns it into a
            :class:`ConfigError` naming the key path (``env.num_envs: expected > 0, got -5``).
    """
    checks = [
        (positive, lambda v: v > 0, "> 0"),
        (non_negative, lambda v: v >= 0, ">= 0"),
        (fraction, lambda v: 0 <= v <= 1, "a value in [0, 1]"),
        (ordered, lambda v: v[0] <= v[1], "[min, max] with min <= max"),
    ]
    for names, holds, expected in checks:
        for name in names:
            value = getattr(obj, name)
            if value is not None and not holds(value):
                raise FieldValueError(type(obj).__name__, name, value, expected)


def to_dict(obj: Any) -> Any:
    """A dataclass (nested, including term tables) as plain dicts, lists and scalars."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_dict(v) for v in obj]
    return obj


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``override`` merged into ``base``: tables merge key by key, everything else is replaced."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_override(text: str) -> dict[str, Any]:
    """``'a.b.c=VALUE'`` as the nested mapping ``{'a': {'b': {'c': VALUE}}}``; VALUE is parsed as TOML."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigError(f"override '{text}' is not of the form key.path=VALUE")
    try:
        value: Any = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word such as cuda or my_run
    for part in reversed(key.split(".")):
        value = {part: value}
    return value


def load_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a dict, with the file named in any error."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {e}") from None


def from_dict(cls: type[C], data: Mapping[str, Any], *, path: str = "") -> C:
    """Build dataclass ``cls`` from ``data``, strictly: unknown keys and wrong types are errors.

    Keys missing from ``data`` keep their dataclass defaults. A ``ValueError`` of the dataclass's own check
    (``__post_init__``, e.g. an order of temperatures) becomes a :class:`ConfigError` naming the table.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or '<root>'}: expected a table for {cls.__name__}, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        key_path = f"{path}.{key}" if path else key
        if key not in fields:
            raise ConfigError(
                f"unknown config key '{key_path}'{closest(key, list(fields))}; "
                f"valid keys{' of ' + path if path else ''}: {', '.join(fields)}"
            )
        registry = fields[key].metadata.get("registry")
        if registry is not None:
            kwargs[key] = _term_table(registry, value, key_path)
        else:
            kwargs[key] = _convert(hints[key], value, key_path)
    try:
        return cls(**kwargs)
    except FieldValueError as error:
        key_path = f"{path}.{error.name}" if path else error.name
        raise ConfigError(f"{key_path}: expected {error.expected}, got {error.value!r}") from None
    except ValueError as error:  # the dataclass's own check of values that fit their types
        raise ConfigError(f"{path or '<root>'}: {error}") from None


def build(
    cls: type[C], files: Sequence[str | Path] = (), overrides: Sequence[str] = (), *, section: str = ""
) -> C:
    """Defaults of ``cls``, then each TOML file, then each ``key=VALUE`` override, checked.

    With ``section`` (a dotted key such as ``env.thermal``), ``cls`` is that table of the files: only it
    is read of each, and the overrides' keys are ``cls``'s.
    """
    data: dict[str, Any] = to_dict(cls())
    for file in files:
        table = load_toml(file)
        for key in section.split(".") if section else ():
            table = table.get(key, {})
        data = merge(data, table)
    for text in overrides:
        data = merge(data, parse_override(text))
    return from_dict(cls, data, path=section)


def to_toml(obj: Any) -> str:
    """A dataclass or nested mapping as TOML text that :func:`build` reads back to an equal config."""
    data = to_dict(obj)
    lines: list[str] = []
    _write_table(data, [], lines)
    return "\n".join(lines).strip() + "\n"


def replace(obj: C, overrides: Sequence[str]) -> C:
    """A copy of config ``obj`` with ``key=VALUE`` overrides applied and checked."""
    data = to_dict(obj)
    for text in overrides:
        data = merge(data, parse_override(text))
    return from_dict(type(obj), data)


def _term_table(registry: Registry[Any], value: Any, path: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{path}: expected a table of {registry.kind}s, got {value!r}")
    table = {}
    for name, params in value.items():
        if name not in registry:
            raise ConfigError(f"{path}: {registry.unknown_message(name)}")
        params_cls = registry.get(name).Params
        if isinstance(params, params_cls):
            table[name] = params
        else:
            table[name] = from_dict(params_cls, params, path=f"{path}.{name}")
    return table


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, path: str) -> Any:
    """``value`` checked against type hint ``tp`` (and converted: lists to tuples, ints to floats)."""
    origin, args = get_origin(tp), get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, path)
            except ConfigError:
                pass
        raise ConfigError(f"{path}: {value!r} does not fit {_type_name(tp)}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: {value!r} is not one of {', '.join(map(repr, args))}")
        return value
    if dataclasses.is_dataclass(tp):
        if dataclasses.is_dataclass(value):
            return value
        return from_dict(tp, value, path=path)
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list ({_type_name(tp)}), got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}: {value!r}")
            items = [_convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))]
        else:
            item_tp = args[0] if args else Any
            items = [_convert(item_tp, v, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a table, got {value!r}")
        value_tp = args[1] if args else Any
        return {k: _convert(value_tp, v, f"{path}.{k}") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp in (bool, str):
        if not isinstance(value, tp):
            raise ConfigError(f"{path}: expected {tp.__name__}, got {value!r}")
        return value
    raise ConfigError(f"{path}: unsupported field type {_type_name(tp)}")  # a schema bug, not user input


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise ConfigError(f"cannot write {value!r} to TOML")


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else f'"{key}"'


def _write_table(data: Mapping[str, Any], prefix: list[str], lines: list[str]) -> None:
    scalars = {k: v for k, v in data.items() if not isinstance(v, Mapping) and v is not None}
    tables = {k: v for k, v in data.items() if isinstance(v, Mapping)}
    if prefix and (scalars or not tables):
        lines.append(f"\n[{'.'.join(_toml_key(p) for p in prefix)}]")
    for key, value in scalars.items():
        lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in tables.items():
        _write_table(value, [*prefix, key], lines)
