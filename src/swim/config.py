"""Dataclass configs: presets, validation that names the field, overrides from the CLI, JSON round trips.

Every part owns one config dataclass deriving from :class:`Config`. A command composes part configs
into one dataclass (fields that are themselves configs). Conventions:

* ``PRESETS`` maps a preset name (``debug``, ``quick``, ``paper``) to field overrides; fields not
  named keep the dataclass default, which should equal the ``paper`` value unless noted.
* ``validate`` raises :class:`ConfigError` naming the field (use :meth:`Config.check`).
* Derived values are properties, never written back.
* ``with_overrides({"worldmodel.deter": "600"})`` returns a new validated config; strings are parsed
  with the field's type, so ``--set`` on the CLI reaches every field.
* ``ALIASES`` maps a field to old spellings of its values (``{"precision": {"bf16": "bfloat16"}}``): they
  are accepted everywhere (constructor, ``--set``, saved JSON) and stored as the canonical value.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from pathlib import Path
from typing import Any, ClassVar, Mapping, Self

from swim.atomic import atomic_write_text
from swim.errors import SwimError, reason

PRESET_NAMES = ("debug", "quick", "paper")


class ConfigError(SwimError, ValueError):
    """An invalid config value; the message names the field and the fix."""


@dataclasses.dataclass(frozen=True)
class Config:
    """Base of every config dataclass (frozen: configs are never mutated at run time)."""

    PRESETS: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    ALIASES: ClassVar[Mapping[str, Mapping[str, str]]] = {}
    #: presets of this config alone, each a base preset plus overrides: name -> (base, {"key": "value"})
    DERIVED_PRESETS: ClassVar[Mapping[str, tuple[str, Mapping[str, str]]]] = {}
    #: what a field added later meant before it existed: a saved config without it loads this value, not the default
    LEGACY: ClassVar[Mapping[str, Any]] = {}

    def __post_init__(self) -> None:
        for name in self.ALIASES:
            object.__setattr__(self, name, self._unalias(name, getattr(self, name)))
        self.validate()

    @classmethod
    def _unalias(cls, name: str, value: Any) -> Any:
        """The canonical spelling of ``value`` for field ``name`` (see ``ALIASES``)."""
        aliases = cls.ALIASES.get(name, {})
        return aliases.get(value, value) if isinstance(value, str) else value

    def validate(self) -> None:
        """Raise :class:`ConfigError` for invalid values. Subclasses extend this."""

    def check(self, condition: bool, field: str, message: str) -> None:
        """Raise ``ConfigError('<Class>.<field> = <value>: <message>')`` unless ``condition``."""
        if not condition:
            value = getattr(self, field, "?")
            raise ConfigError(f"{type(self).__name__}.{field} = {value!r}: {message}")

    @classmethod
    def preset_names(cls) -> tuple[str, ...]:
        """The presets this config offers: the shared ones, then its own derived ones."""
        return PRESET_NAMES + tuple(cls.DERIVED_PRESETS)

    @classmethod
    def preset(cls, name: str) -> Self:
        """The config of preset ``name``; nested configs take the same preset (a derived preset: its base's)."""
        if name in cls.DERIVED_PRESETS:
            base, overrides = cls.DERIVED_PRESETS[name]
            return cls.preset(base).with_overrides(dict(overrides))
        if name not in PRESET_NAMES:
            raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(cls.preset_names())}")
        kwargs: dict[str, Any] = {}
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            sub = _config_class(hints[f.name])
            if sub is not None:
                kwargs[f.name] = sub.preset(name)
        for key, value in cls.PRESETS.get(name, {}).items():
            if "." in key:
                raise ConfigError(f"{cls.__name__}.PRESETS[{name!r}]: nested key {key!r}; set it in the sub-config")
            kwargs[key] = value
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (nested configs become dicts, tuples become lists)."""
        return json.loads(json.dumps(dataclasses.asdict(self), default=_json_default))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Self:
        """Inverse of :meth:`to_dict`; unknown keys are an error (a config from another version), missing ones take
        their :attr:`LEGACY` value where they have one, else the default."""
        data = {**cls.LEGACY, **data}
        hints = typing.get_type_hints(cls)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"{cls.__name__}: unknown field(s) {unknown}; known: {sorted(names)}")
        kwargs = {}
        for key, value in data.items():
            sub = _config_class(hints[key])
            if sub is not None and not isinstance(value, Mapping):
                raise ConfigError(f"{cls.__name__}.{key} = {value!r}: expected an object of {sub.__name__} fields")
            kwargs[key] = sub.from_dict(value) if sub is not None else _coerce(cls._unalias(key, value), hints[key], f"{cls.__name__}.{key}")
        return cls(**kwargs)

    def save(self, path: str | Path) -> None:
        """Write the config as JSON (atomically)."""
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """The config saved in ``path``; any problem with the file raises ConfigError naming it."""
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:  # missing, unreadable, not UTF-8, not JSON
            raise ConfigError(f"{path}: cannot read config ({reason(exc)})") from exc
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: holds a JSON {type(data).__name__}, expected an object of {cls.__name__} fields")
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from exc
        except Exception as exc:  # a value of a type no field takes (a list for a number, an object for a string)
            raise ConfigError(f"{path}: not a valid {cls.__name__} ({reason(exc)})") from exc

    def with_overrides(self, overrides: Mapping[str, Any]) -> Self:
        """A copy with dotted-path overrides applied; string values are parsed by field type."""
        nested: dict[str, dict[str, Any]] = {}
        direct: dict[str, Any] = {}
        hints = typing.get_type_hints(type(self))
        names = {f.name for f in dataclasses.fields(self)}
        for key, value in overrides.items():
            head, _, rest = key.partition(".")
            if head not in names:
                raise ConfigError(
                    f"{type(self).__name__}: no field {head!r} (from override {key!r}); known: {sorted(names)}"
                )
            if rest:
                if _config_class(hints[head]) is None:
                    raise ConfigError(f"{type(self).__name__}.{head} is not a nested config (override {key!r})")
                nested.setdefault(head, {})[rest] = value
            else:
                direct[head] = _coerce(self._unalias(head, value), hints[head], f"{type(self).__name__}.{head}")
        for head, sub in nested.items():
            direct[head] = getattr(self, head).with_overrides(sub)
        return dataclasses.replace(self, **direct)


def _config_class(tp: Any) -> type[Config] | None:
    return tp if isinstance(tp, type) and issubclass(tp, Config) else None


def _json_default(obj: Any) -> Any:
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {obj!r}")


def _coerce(value: Any, tp: Any, name: str) -> Any:
    """Parse ``value`` (often a CLI string) into type ``tp``; errors name the field."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            if type(None) in args:
                return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, name)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError("; ".join(errors) or f"{name}: cannot parse {value!r}")
    if origin is typing.Literal:
        for arg in args:
            try:
                if _coerce(value, type(arg), name) == arg:
                    return arg
            except ConfigError:
                pass
        raise ConfigError(f"{name} = {value!r}: must be one of {list(args)}")
    if origin in (tuple, list):
        if isinstance(value, str):
            text = value.strip()
            try:
                items = json.loads(text) if text.startswith("[") else [v for v in text.split(",") if v.strip()]
            except ValueError as exc:
                raise ConfigError(f"{name} = {value!r}: not a JSON list ({exc})") from None
        else:
            try:
                items = list(value)
            except TypeError:
                raise ConfigError(f"{name} = {value!r}: expected a list of values") from None
        if not isinstance(items, list):
            raise ConfigError(f"{name} = {value!r}: expected a list of values")
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            out = [_coerce(v, args[0], name) for v in items]
        elif origin is tuple and args:
            if len(items) != len(args):
                raise ConfigError(f"{name} = {value!r}: expected {len(args)} values")
            out = [_coerce(v, a, name) for v, a in zip(items, args)]
        else:
            out = [_coerce(v, args[0], name) if args else v for v in items]
        return tuple(out) if origin is tuple else out
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{name} = {value!r}: expected true or false")
    if tp in (int, float, str):
        if tp is not str and isinstance(value, bool) or tp is str and not isinstance(value, (str, int, float, Path)):
            raise ConfigError(f"{name} = {value!r}: expected {tp.__name__}")
        try:
            if tp is int and isinstance(value, float) and not value.is_integer():
                raise ValueError("not an integer")
            return tp(value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ConfigError(f"{name} = {value!r}: expected {tp.__name__}") from exc
    if tp is Path:
        return Path(value)
    return value


def parse_overrides(pairs: list[str] | None) -> dict[str, str]:
    """Parse CLI ``--set key=value`` pairs."""
    out: dict[str, str] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {pair!r}: expected key=value, e.g. --set train.batch_size=16")
        out[key.strip()] = value.strip()
    return out
