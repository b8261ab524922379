"""World names usable on the command line, resolved to :class:`World` objects.

A name is either a bare built-in (``fig13``, ``env1`` … ``env4``, ``london``) or
``kind:ARG,key=value,...`` where ``kind`` is a registered family (``trap``, ``movingai``,
``file``, ``london``, ``geojson``). Families register themselves with :func:`register_family`;
bare names with :func:`register_world`. Resolution returns the world and a note saying how it
was made (for instance where a MovingAI map's start and goal came from).
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from .errors import ParameterError, UnknownNameError
from .names import did_you_mean
from .world import World


@dataclass(frozen=True)
class Resolved:
    """A resolved world name: the world and a one-line note of how it was built (may be empty)."""

    world: World
    note: str = ""


#: family(positional_args, keyword_args) -> Resolved
FamilyBuilder = Callable[[list[str], dict[str, str]], Resolved]

_BUILTINS: dict[str, tuple[Callable[[], World], str]] = {}
_FAMILIES: dict[str, tuple[FamilyBuilder, str]] = {}
# Modules that register worlds or families on import; imported lazily so that resolving a
# built-in does not pay for every family's dependencies.
_PROVIDERS = ("worldgen.generators", "worldgen.movingai", "worldgen.worldfile", "worldgen.london")
_loaded = False


def register_world(name: str, builder: Callable[[], World], summary: str) -> None:
    """Register a bare built-in world name."""
    _BUILTINS[name] = (builder, summary)


def register_family(kind: str, builder: FamilyBuilder, summary: str) -> None:
    """Register a ``kind:...`` family of worlds."""
    _FAMILIES[kind] = (builder, summary)


def _load_providers() -> None:
    global _loaded
    if _loaded:
        return
    for mod in _PROVIDERS:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:  # a provider that exists but fails to import is a real bug
                raise
    _loaded = True


def split_spec(spec: str) -> tuple[list[str], dict[str, str]]:
    """Split ``a,b,key=value,...`` into positional parts and keyword parts."""
    pos: list[str] = []
    kw: dict[str, str] = {}
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        if "=" in part:
            k, v = part.split("=", 1)
            k = k.strip()
            if not k:
                raise ParameterError(f"empty parameter name in {spec!r}")
            if k in kw:
                raise ParameterError(f"parameter {k!r} given twice in {spec!r}")
            kw[k] = v.strip()
        else:
            pos.append(part)
    return pos, kw


def resolve(name: str) -> Resolved:
    """Resolve a world name to a world; raises :class:`UnknownNameError` or a format error."""
    _load_providers()
    name = name.strip()
    kind, sep, rest = name.partition(":")
    if not sep:
        if name in _BUILTINS:
            return Resolved(_BUILTINS[name][0]())
        if name in _FAMILIES:
            return _FAMILIES[name][0]([], {})
        hint = did_you_mean(name, [*_BUILTINS, *_FAMILIES])
        raise UnknownNameError(f"unknown world {name!r}{hint}; known: {', '.join(sorted(_BUILTINS))}, "
                               f"or one of the families {', '.join(k + ':...' for k in sorted(_FAMILIES))}")
    if kind not in _FAMILIES:
        raise UnknownNameError(f"unknown world family {kind!r} in {name!r}{did_you_mean(kind, _FAMILIES)}; "
                               f"known: {', '.join(sorted(_FAMILIES))}")
    pos, kw = split_spec(rest)
    return _FAMILIES[kind][0](pos, kw)


def load_world(name: str) -> World:
    """Shorthand for ``resolve(name).world``."""
    return resolve(name).world


def listing() -> list[tuple[str, str]]:
    """(name, summary) of every built-in world and family, built-ins first."""
    _load_providers()
    rows = [(n, s) for n, (_, s) in sorted(_BUILTINS.items())]
    rows += [(f"{k}:...", s) for k, (_, s) in sorted(_FAMILIES.items())]
    return rows
