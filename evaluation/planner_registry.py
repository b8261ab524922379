"""Planners by name, with typed, validated parameters (the CLI's ``--planner NAME --param k=v``).

``planner_names()`` lists the names, ``planner_spec(name)`` describes one (summary and parameter
schema: type, default, range, help), ``make_planner(name, params)`` builds a
:class:`worldgen.planning.Planner`. Parameter values may be strings (from the command line) or
numbers; unknown names raise :class:`UnknownNameError`, unknown parameters and bad values
:class:`ParameterError`. Lengths are in cells (so defaults suit every map scale); results are metres.

Every planner's ``reached`` trajectory is re-checked by the shared validator
(:func:`worldgen.continuous.validate_trajectory`) for the disc of radius ``radius``; A* is wrapped
so its cell path is checked the same way (legal grid paths are collision free for a disc of
radius up to half a cell, see :mod:`worldgen.continuous`).
"""
from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from typing import Any, Callable

from worldgen.continuous import DEFAULT_RADIUS_CELLS, checked_result, continuous_world
from worldgen.errors import ParameterError, UnknownNameError
from worldgen.names import did_you_mean, fold_case
from worldgen.params import parse_float, parse_int
from worldgen.planning import Budget, Outcome, Planner, PlanResult
from worldgen.world import World

__all__ = ["ParamSpec", "PlannerSpec", "make_planner", "planner_names", "planner_spec"]


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``kind`` in {"int", "float", "bool", "choice"}, default, closed range or choices."""

    name: str
    kind: str
    default: Any
    help: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] = ()

    def parse(self, value: str | float | int) -> Any:
        key = self.name
        if self.kind == "bool":
            if isinstance(value, bool):
                return value
            s = str(value).strip().lower()
            if s in ("1", "true", "yes", "on"):
                return True
            if s in ("0", "false", "no", "off"):
                return False
            raise ParameterError(f"parameter {key}={value!r}: expected a boolean (1/0, true/false)")
        if self.kind == "choice":
            s = str(value).strip()
            if s not in self.choices:
                raise ParameterError(f"parameter {key}={value!r}: expected one of {', '.join(self.choices)}")
            return s
        if isinstance(value, bool):
            raise ParameterError(f"parameter {key}={value!r}: expected a number")
        if self.kind == "int":
            if isinstance(value, float) and not value.is_integer():
                raise ParameterError(f"parameter {key}={value!r}: expected an integer")
            return parse_int(key, str(int(value)) if isinstance(value, float) else str(value),
                             min_value=None if self.min is None else int(self.min),
                             max_value=None if self.max is None else int(self.max))
        return parse_float(key, str(value), min_value=self.min, max_value=self.max)

    def schema(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": self.kind, "default": self.default, "help": self.help}
        if self.min is not None:
            d["min"] = self.min
        if self.max is not None:
            d["max"] = self.max
        if self.choices:
            d["choices"] = list(self.choices)
        return d


@dataclass(frozen=True)
class PlannerSpec:
    """A registered planner: name, one-line summary, parameters and the factory taking parsed values."""

    name: str
    summary: str
    params: tuple[ParamSpec, ...]
    factory: Callable[[dict[str, Any]], Planner]
    available: bool = True
    unavailable_reason: str = ""
    #: Parameters added (or whose default changed) after results were stored, with the value that
    #: reproduces the old behaviour: a run key names them while they resolve to anything else.
    added: tuple[tuple[str, Any], ...] = ()

    def schema(self) -> dict[str, Any]:
        return {"name": self.name, "summary": self.summary, "available": self.available,
                "params": {p.name: p.schema() for p in self.params}}


_RADIUS = ParamSpec("radius", "float", DEFAULT_RADIUS_CELLS, "UAV disc radius (cells)", 0.0, 10.0)


@dataclass
class _ValidatedGridPlanner:
    """A grid planner (A*) whose reached cell path is re-checked for the disc by the shared validator."""

    inner: Any
    radius: float
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return str(self.inner.name)

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        res = self.inner.plan(world, budget, seed)
        cw = continuous_world(world, self.radius)
        cw.check_start_goal()
        outcome = res.outcome
        return checked_result(cw, self.name, res.trajectory, res.time_s, res.stats, self.params,
                              outcome=outcome, cells=res.cells) if outcome is Outcome.REACHED else \
            PlanResult(self.name, outcome, res.trajectory, res.length_m, res.time_s, res.cells, res.stats, self.params)


def _astar_factory(p: dict[str, Any]) -> Planner:
    from baselines.astar import AStarPlanner

    return _ValidatedGridPlanner(AStarPlanner(), p["radius"], dict(p))


def _ompl_factory(key: str) -> Callable[[dict[str, Any]], Planner]:
    def make(p: dict[str, Any]) -> Planner:
        from baselines.sampling import OmplPlanner

        stop = None if p["stop_on_first"] == "auto" else p["stop_on_first"] == "yes"
        return OmplPlanner(key, radius=p["radius"], range=p["range"], goal_bias=p["goal_bias"],
                           simplify=p["simplify"], checker=p["checker"], stop_on_first=stop, params=dict(p))
    return make


def _apf_factory(rs: bool) -> Callable[[dict[str, Any]], Planner]:
    def make(p: dict[str, Any]) -> Planner:
        from baselines.apf import APFParams, APFPlanner

        cfg = APFParams(**{k: v for k, v in p.items() if k in APFParams.__dataclass_fields__})
        return APFPlanner(rs=rs, config=cfg, params=dict(p))
    return make


_OMPL_PARAMS = (
    _RADIUS,
    ParamSpec("range", "float", 0.0, "maximum motion length (cells); 0 = OMPL's default", 0.0, 1e6),
    ParamSpec("goal_bias", "float", 0.05, "probability of sampling the goal (RRT family)", 0.0, 1.0),
    ParamSpec("simplify", "bool", True, "simplify the solution path (length reported before and after)"),
    ParamSpec("checker", "choice", "raster", "collision checker for OMPL's callbacks",
              choices=("raster", "fcl")),
    ParamSpec("stop_on_first", "choice", "auto", "stop at the first solution (auto: non-optimal planners only)",
              choices=("auto", "yes", "no")),
)


def _apf_params(rs: bool) -> tuple[ParamSpec, ...]:
    base = (
        _RADIUS,
        ParamSpec("step", "float", 0.2, "fixed step length (cells)", 1e-3, 10.0),
        ParamSpec("k_att", "float", 1.0, "attractive gain (conic pull magnitude)", 1e-6, 1e6),
        ParamSpec("k_rep", "float", 0.02, "repulsive gain", 0.0, 1e6),
        ParamSpec("rho0", "float", 0.5, "repulsion influence radius from the disc's edge (cells)", 1e-3, 1e3),
        ParamSpec("goal_tol", "float", 0.5, "distance to the goal that ends the run (cells)", 1e-3, 1e3),
        ParamSpec("max_steps", "int", 0, "step cap (0 = 6 (H + W) / step)", 0, 10**8),
        ParamSpec("window", "int", 0, "stall window in steps (0 = (H + W) / step)", 0, 10**8),
        ParamSpec("min_gain", "float", 0.5, "cost-to-go gain (cells) required per window", 0.0, 1e6),
        ParamSpec("revisit_tol", "float", 0.0, "revisit tolerance (cells; 0 = step / 50)", 0.0, 1e3),
    )
    if not rs:
        return base
    return base + (
        ParamSpec("arrive_tol", "float", 0.5, "distance to a border-part target that counts as arrival (cells)",
                  1e-3, 1e3),
        ParamSpec("region", "int", 0, "segmentation region size N (0 = the world's, else 6)", 0, 10**6),
        ParamSpec("parts", "int", 0, "segmentation parts per side λ (0 = the world's, else 2)", 0, 10**6),
        ParamSpec("nodes", "choice", "components", "border-graph nodes: paper (Algorithm 1, a part is one node) "
                  "or components (a part split into its pieces connected inside the region)",
                  choices=("paper", "components")),
        ParamSpec("refine", "bool", True, "when stuck short of a border part, follow the finest segmentation "
                  "(N=3, λ=1) until that part is reached or passed"),
        ParamSpec("stuck", "float", 3.0, "travel (cells) without headway toward a target that counts as stuck",
                  1e-3, 1e6),
        ParamSpec("escape", "bool", True, "when pinned against an obstacle (chattering, target out of sight), "
                  "follow its boundary until the target is in sight from closer (Bug2's leaving rule)"),
    )


def _registry() -> dict[str, PlannerSpec]:
    specs: dict[str, PlannerSpec] = {}
    if importlib.util.find_spec("baselines.astar") is not None:
        specs["astar"] = PlannerSpec("astar", "optimal 8-connected A* on the grid (no corner cutting)",
                                     (_RADIUS,), _astar_factory)
    from baselines.sampling import SAMPLING_PLANNERS

    try:
        from baselines import ompl_adapter
        have = {k: ompl_adapter.available(k) for k in SAMPLING_PLANNERS}
        why = "not provided by the installed ompl bindings"
    except ImportError as exc:  # ompl missing altogether
        have = {k: False for k in SAMPLING_PLANNERS}
        why = f"ompl cannot be imported ({exc})"
    for key, summary in SAMPLING_PLANNERS.items():
        specs[key] = PlannerSpec(key, summary, _OMPL_PARAMS, _ompl_factory(key), have[key],
                                 "" if have[key] else why)
    specs["apf"] = PlannerSpec("apf", "artificial potential field toward the goal (trapped by local minima)",
                               _apf_params(False), _apf_factory(False))
    specs["apf-rs"] = PlannerSpec("apf-rs", "APF pulled along the region-segmentation border-part route",
                                  _apf_params(True), _apf_factory(True),
                                  added=(("nodes", "paper"), ("escape", False)))
    return specs


_SPECS: dict[str, PlannerSpec] | None = None


def _specs() -> dict[str, PlannerSpec]:
    global _SPECS
    if _SPECS is None:
        _SPECS = _registry()
    return _SPECS


def planner_names() -> list[str]:
    """Every registered planner name (including ones the installed OMPL lacks; see ``available``)."""
    return list(_specs())


def planner_spec(name: str) -> PlannerSpec:
    """The spec of planner ``name`` (case-insensitive where unambiguous); :class:`UnknownNameError` if none."""
    specs = _specs()
    spec = specs.get(name) or specs.get(fold_case(name, specs) or "")
    if spec is None:
        raise UnknownNameError(f"unknown planner {name!r}{did_you_mean(name, specs)}; known: {', '.join(specs)}")
    return spec


def make_planner(name: str, params: dict[str, str | float | int] | None = None) -> Planner:
    """Build planner ``name`` with ``params`` (strings or numbers), validated against its spec."""
    spec = planner_spec(name)
    if not spec.available:
        raise UnknownNameError(f"planner {name!r}: {spec.unavailable_reason}")
    params = dict(params or {})
    known = {p.name: p for p in spec.params}
    bad = sorted(set(params) - set(known))
    if bad:
        raise ParameterError(f"planner {name}: unknown parameter(s) {', '.join(bad)}; "
                             f"known: {', '.join(known) or 'none'}")
    values = {p.name: p.default for p in spec.params}
    for k, v in params.items():
        values[k] = known[k].parse(v)
    for k, v in values.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise ParameterError(f"parameter {k}={v}: must be finite")
    return spec.factory(values)


def planner_key_parts(name: str, params: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """What of planner ``name``'s ``params`` (as written) enters a run key, given its added
    parameters (``PlannerSpec.added``): the written params less those written at their old value,
    and the added parameters that resolve (written or by default) to anything else. So stored runs
    keep their keys exactly while a run's behaviour is the old one, and a changed default never
    reuses runs stored under the old one."""
    spec = _specs().get(name)
    if spec is None or not spec.added:
        return params, {}
    known = {p.name: p for p in spec.params}
    old = dict(spec.added)
    resolved = {k: known[k].parse(params[k]) if k in params else known[k].default for k in old}
    kept = {k: v for k, v in params.items() if not (k in old and resolved[k] == old[k])}
    return kept, {k: v for k, v in resolved.items() if v != old[k]}
