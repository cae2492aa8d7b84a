"""Typed stage configs: build frozen dataclasses from plain dicts, strictly.

A stage's config is a frozen dataclass with a one-line docstring under each field. This
module turns YAML values into such a dataclass, rejecting unknown keys (with the closest valid
name), values of the wrong type and choices outside a ``Literal``, always with one line that
names the key, what was expected and what was given.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
import types
from functools import cache
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml

from synth.errors import ConfigError, did_you_mean


def _describe(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(_describe(a) for a in get_args(tp))
    if tp is type(None):
        return "null"
    if origin in (tuple, list):
        args = [a for a in get_args(tp) if a is not Ellipsis]
        return f"list of {_describe(args[0])}" if args else "list"
    if dataclasses.is_dataclass(tp):
        return f"mapping ({tp.__name__})"
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against type ``tp`` and convert lists to tuples for hashability."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            hint = did_you_mean(str(value), [str(c) for c in choices])
            raise ConfigError(
                f"{where}: expected one of {', '.join(repr(c) for c in choices)}, got {value!r}.{hint}"
            )
        return value
    if origin in (Union, types.UnionType):
        for arg in get_args(tp):
            try:
                return _coerce(value, arg, where)
            except ConfigError:
                continue
        raise ConfigError(f"{where}: expected {_describe(tp)}, got {value!r}")
    if tp is type(None):
        if value is not None:
            raise ConfigError(f"{where}: expected null, got {value!r}")
        return None
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected {_describe(tp)}, got {value!r}")
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis or len(args) == 1:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if args:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(args, value)))
        return tuple(value)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected {_describe(tp)}, got {value!r}")
        return build_config(tp, value, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise ConfigError(f"{where}: expected {_describe(tp)}, got {value!r}")
    return value


def build_config(cls: type, data: dict[str, Any] | None, where: str = "") -> Any:
    """Build the frozen dataclass ``cls`` from ``data``, strictly.

    Args:
        cls: A dataclass type.
        data: Field values; missing fields take their defaults.
        where: Prefix naming the config in error messages (e.g. ``"regimes"``).

    Raises:
        ConfigError: Unknown key, wrong type, value outside its choices, or a check in the
            dataclass's ``__post_init__`` failed (its ``ValueError`` is re-raised with the key).

    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class C:
    ...     k: int = 2
    >>> build_config(C, {"k": 3})
    C(k=3)
    """
    data = dict(data or {})
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{where}." if where else ""
    for key in data:
        if key not in fields:
            hint = did_you_mean(key, fields)
            raise ConfigError(
                f"unknown key `{prefix}{key}`.{hint} Valid keys: {', '.join(sorted(fields))}"
            )
    values = {k: _coerce(v, hints[k], f"{prefix}{k}") for k, v in data.items()}
    try:
        return cls(**values)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}" if where else str(exc)) from None
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}" if where else str(exc)) from exc


def check_positive(config: Any, *names: str) -> None:
    """Raise ConfigError naming the first of ``names`` whose value is below 1 (for ``__post_init__``)."""
    for name in names:
        value = getattr(config, name)
        if value < 1:
            raise ConfigError(f"{name}: expected a positive integer, got {value}")


#: ``dataclasses.field(metadata=UNKEYED)``: a field of how a stage runs, not of what it computes (a
#: worker count whose runs give the same artifacts either way). Left out of the node's cache key and
#: of ``config_to_dict(..., keyed=True)``, so setting it (or adding it) never re-keys a run; recorded in
#: the manifest's ``settings``.
UNKEYED = {"keyed": False}


def is_keyed(f: dataclasses.Field) -> bool:
    """Whether a config field enters the cache key (all do except those marked :data:`UNKEYED`)."""
    return f.metadata.get("keyed", True)


def config_to_dict(config: Any, keyed: bool = False) -> dict[str, Any]:
    """Return a dataclass config as plain JSON-able values (tuples become lists); ``keyed``: only
    the fields that enter the cache key (:data:`UNKEYED` ones left out, at any depth).

    >>> from dataclasses import dataclass, field
    >>> @dataclass(frozen=True)
    ... class C:
    ...     k: int = 2
    ...     workers: int = field(default=1, metadata=UNKEYED)
    >>> config_to_dict(C()), config_to_dict(C(), keyed=True)
    ({'k': 2, 'workers': 1}, {'k': 2})
    """

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v) if not keyed or is_keyed(f)}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v

    return plain(config)


def unkeyed_settings(config: Any) -> dict[str, Any]:
    """The top-level :data:`UNKEYED` fields of a dataclass config and their values (``{}`` if none)."""
    if not dataclasses.is_dataclass(config):
        return {}
    return {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if not is_keyed(f)}


@cache
def field_docs(cls: type) -> dict[str, str]:
    """Read the one-line docstring written under each dataclass field (CleanRL style), the class's own
    over those of the dataclasses it extends (a stage config that extends :class:`synth.ppo.config.PPOConfig`)."""
    docs: dict[str, str] = {}
    for klass in reversed([k for k in cls.__mro__ if dataclasses.is_dataclass(k)]):
        docs.update(_own_field_docs(klass))
    return docs


def _own_field_docs(cls: type) -> dict[str, str]:
    """The field docstrings written in ``cls``'s own body."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    docs: dict[str, str] = {}
    body = ast.parse(source).body[0].body  # type: ignore[attr-defined]
    for node, after in zip(body, body[1:]):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def describe_config(cls: type) -> list[tuple[str, str, str, str]]:
    """Rows ``(name, type, default, doc)`` for every field of a config dataclass."""
    hints = get_type_hints(cls)
    docs = field_docs(cls)
    rows = []
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            default = repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = repr(f.default_factory())  # type: ignore[misc]
        else:
            default = "(required)"
        rows.append((f.name, _describe(hints[f.name]), default, docs.get(f.name, "")))
    return rows


def parse_override(text: str) -> tuple[str, str, Any]:
    """Parse ``--set node.key=value`` into ``(node, key, value)``; value is read as YAML.

    The key may be a path below the node (``curriculum.0.steps``, see :func:`set_nested`).

    >>> parse_override("regimes.ks=[2,3]")
    ('regimes', 'ks', [2, 3])
    >>> parse_override("teacher.curriculum.0.steps=5000")
    ('teacher', 'curriculum.0.steps', 5000)
    """
    if "=" not in text:
        raise ConfigError(f"--set expects node.key=value, got {text!r}")
    path, raw = text.split("=", 1)
    if "." not in path or not all(path.split(".", 1)):
        raise ConfigError(f"--set expects node.key=value (e.g. teacher.seed=1), got {text!r}")
    node, key = path.split(".", 1)
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set {path}: cannot parse value {raw!r}: {exc}") from None
    return node, key, value


def set_nested(data: dict[str, Any], dotted: str, value: Any, config: type | None = None,
               where: str = "") -> None:
    """Set a value at a dotted path of mapping keys and list indices, before validation.

    A field the mapping does not set yet starts from ``config``'s default for it (as plain
    values), so a path can reach into a default: ``curriculum.0.steps`` works on a pipeline
    that leaves the teacher's curriculum at its default. Other missing keys start as empty
    mappings; unknown fields are left for :func:`build_config` to name.

    Args:
        data: A node's YAML mapping, changed in place.
        dotted: The path below the node (``curriculum.0.steps``).
        value: The value to set (already read as YAML).
        config: The node's config dataclass, whose field defaults seed missing fields.
        where: The node's name, for messages.

    Raises:
        ConfigError: An index out of range or not a number, or a path through a scalar.

    >>> d = {"curriculum": [{"env_id": "A", "steps": 10}]}
    >>> set_nested(d, "curriculum.0.steps", 5)
    >>> d
    {'curriculum': [{'env_id': 'A', 'steps': 5}]}
    """
    label = f"--set {where}.{dotted}" if where else f"--set {dotted}"
    parts = dotted.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        if isinstance(node, dict) and part not in node:
            fields = {f.name: f for f in dataclasses.fields(config)} if config and depth == 0 else {}
            node[part] = config_to_dict(_default(fields[part])) if part in fields else {}
        node = _step(node, part, parts[:depth], label)
    if isinstance(node, list):
        node[_index(node, parts[-1], parts[:-1], label)] = value
    elif isinstance(node, dict):
        node[parts[-1]] = value
    else:
        _step(node, parts[-1], parts[:-1], label)  # raises: a path through a scalar


def _default(f: dataclasses.Field) -> Any:
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None if f.default is dataclasses.MISSING else f.default


def _step(node: Any, part: str, above: list[str], label: str) -> Any:
    """The child ``part`` of a mapping or list reached by the path ``above``."""
    if isinstance(node, dict):
        return node[part]
    if isinstance(node, list):
        return node[_index(node, part, above, label)]
    name = ".".join(above) or "the node"
    raise ConfigError(f"{label}: `{name}` is {node!r}, not a mapping or a list, so it has no `{part}`")


def _index(items: list, part: str, above: list[str], label: str) -> int:
    name = ".".join(above)
    if not items:
        raise ConfigError(f"{label}: `{name}` is an empty list, so it has no item `{part}`")
    if not part.isdigit():
        raise ConfigError(f"{label}: `{name}` is a list; expected an index 0..{len(items) - 1}, got `{part}`")
    if int(part) >= len(items):
        raise ConfigError(f"{label}: index {part} is out of range; `{name}` has {len(items)} item(s) "
                          f"(0..{len(items) - 1})")
    return int(part)


__all__ = [
    "build_config",
    "check_positive",
    "UNKEYED",
    "config_to_dict",
    "is_keyed",
    "unkeyed_settings",
    "describe_config",
    "field_docs",
    "parse_override",
    "set_nested",
]
