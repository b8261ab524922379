"""The planner and learned-backend registries experiments name their entries from.

One job: turn an ``[[planner]]`` name (registry name, plugin-registered name or
``module:factory``) into a planner, an ``[[agent]] algo`` into a learned backend, and check an
entry before anything runs. Plugins register with :func:`register_planner` and
:func:`register_backend`; the built-in backends (:mod:`evaluation.learned_backends`) are loaded
on first use.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, Callable

from worldgen.errors import ParameterError, UnknownNameError
from worldgen.planning import Planner

from .learned_types import LearnedBackend

if TYPE_CHECKING:
    from .experiment import Entry


class NotAvailableError(UnknownNameError):
    """A planner or agent named by an experiment does not exist (yet) in this installation."""


PlannerFactory = Callable[[dict[str, Any]], Planner]
_EXTRA_PLANNERS: dict[str, PlannerFactory] = {}


def register_planner(name: str, factory: PlannerFactory) -> None:
    """Make a planner available to experiments under ``name`` (for plugins; the registry comes first)."""
    _EXTRA_PLANNERS[name] = factory


def _registry() -> Any | None:
    try:
        return importlib.import_module("evaluation.planner_registry")
    except ModuleNotFoundError as exc:
        if exc.name == "evaluation.planner_registry":
            return None
        raise


def available_planners() -> list[str]:
    """Every planner name an experiment can use here."""
    names = set(_EXTRA_PLANNERS)
    reg = _registry()
    if reg is not None:
        names.update(reg.planner_names())
    else:
        try:
            import baselines.astar  # noqa: F401
            names.add("astar")
        except ImportError:
            pass
    return sorted(names)


def make_planner(name: str, params: dict[str, Any]) -> Planner:
    """Build a planner by registry name (or ``module:factory``) with validated parameters."""
    if name in _EXTRA_PLANNERS:
        return _EXTRA_PLANNERS[name](dict(params))
    if ":" in name:
        mod, _, attr = name.partition(":")
        try:
            factory = getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as exc:
            raise NotAvailableError(f"planner {name!r} cannot be imported: {exc}") from None
        return factory(dict(params))
    reg = _registry()
    if reg is not None:
        if name not in reg.planner_names():
            raise NotAvailableError(f"planner {name!r} is not available; available: {', '.join(available_planners())}")
        return reg.make_planner(name, {k: _param_str(v) for k, v in params.items()})
    if name == "astar":
        try:
            from baselines.astar import AStarPlanner
        except ImportError:
            raise NotAvailableError("planner 'astar' is not available (baselines.astar is missing)") from None
        if params:
            raise ParameterError(f"astar: takes no parameters, got {', '.join(sorted(params))}")
        return AStarPlanner()
    raise NotAvailableError(f"planner {name!r} is not available (yet); available: "
                            f"{', '.join(available_planners()) or 'none'}")


def _param_str(v: Any) -> str:
    """Parameters go to the registry as the strings a user would type after ``--param k=``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


_BACKENDS: dict[str, Callable[[], LearnedBackend]] = {}


def register_backend(algo: str, loader: Callable[[], LearnedBackend]) -> None:
    """Make a trainer available to ``[[agent]] algo = ...`` entries (``loader`` imports lazily)."""
    _BACKENDS[algo] = loader


def _backend(algo: str) -> LearnedBackend:
    _load_builtin_backends()
    if algo not in _BACKENDS:
        raise NotAvailableError(f"agent algo {algo!r} is not available (yet); available: "
                                f"{', '.join(sorted(_BACKENDS)) or 'none'}")
    return _BACKENDS[algo]()


def available_algos() -> list[str]:
    _load_builtin_backends()
    return sorted(_BACKENDS)


def _load_builtin_backends() -> None:
    try:
        mod = importlib.import_module("evaluation.learned_backends")
    except ModuleNotFoundError as exc:
        if exc.name != "evaluation.learned_backends":
            raise
        return
    mod.register_all(register_backend)


def check_entry(entry: Entry) -> None:
    """Build the entry's planner (or check its agent config) once, so bad names and values fail early."""
    if entry.kind == "planner":
        make_planner(entry.name, entry.params)
    else:
        _backend(entry.name).check(dict(entry.params))
