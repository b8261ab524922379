"""The one module that imports OMPL (2.x nanobind bindings): a 2-D geometric planning problem for a disc.

- State space: ``RealVectorStateSpace(2)`` over the world's extent in metres.
- State validity: a Python callable doing one raster lookup (``ContinuousWorld.point_free``, or the
  FCL sphere test when ``checker="fcl"``) and counting calls: this callback is the known
  bottleneck of OMPL's Python bindings, so it does nothing else.
- Motion validation: a ``MotionValidator`` subclass doing an exact segment test for the swept disc
  (sphere tracing on the clearance raster, or an FCL capsule), so no fixed resolution can step over
  an obstacle corner. OMPL's own discretised check is never used.
- Seeding: ``ompl.util.RNG.setSeed`` before the planner is allocated (the bindings expose no
  per-planner RNG); one seed per process run, so runs with the same seed and a step budget repeat.
- Budget: wall time (a timed termination condition) and/or a cap on collision checks, state
  validity plus motion checks (``steps``, a Python termination condition: deterministic,
  independent of machine speed).
- PRM and PRM*: OMPL's ``solve`` grows the roadmap in one thread while a second one checks for a
  solution every millisecond, so where it stops depends on thread timing. Here the roadmap is
  grown from this thread instead (OMPL's own ``growRoadmap`` / ``expandRoadmap`` in its 2:1
  ratio, in rounds of 10 milestones or a tenth of the roadmap) and start/goal connectivity is
  checked between rounds, so a seeded PRM run with a step budget repeats exactly too
  (:func:`_roadmap_solve`).

Planners the bindings provide are listed in :data:`OMPL_PLANNERS`; asking for another raises
:class:`~worldgen.errors.UnknownNameError` saying the bindings lack it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

from worldgen.continuous import ContinuousWorld, FclChecker
from worldgen.errors import ParameterError, UnknownNameError

__all__ = ["OMPL_PLANNERS", "OmplRun", "available", "solve"]

ou.setLogLevel(ou.LOG_NONE)

#: planner key -> (OMPL class name, is it an asymptotically optimal planner)
OMPL_PLANNERS: dict[str, tuple[str, bool]] = {
    "rrt": ("RRT", False),
    "rrtstar": ("RRTstar", True),
    "rrtconnect": ("RRTConnect", False),
    "prm": ("PRM", False),
    "prmstar": ("PRMstar", True),
    "bitstar": ("BITstar", True),
    "informedrrtstar": ("InformedRRTstar", True),
}


#: roadmap planners, driven round by round from this thread (see :func:`_roadmap_solve`)
_ROADMAP = frozenset({"prm", "prmstar"})
#: milestones grown by sampling per round (at least; a tenth of the roadmap once it is larger, so the
#: connectivity checks between rounds cost O(roadmap) in total), then half as many by expansion
#: (OMPL's 2:1 grow/expand time ratio)
_ROADMAP_GROW = 10


def available(key: str) -> bool:
    """True when the installed bindings provide the planner ``key``."""
    return key in OMPL_PLANNERS and hasattr(og, OMPL_PLANNERS[key][0])


@dataclass
class OmplRun:
    """What one OMPL solve produced: the path (K,2 metres), OMPL's status and counters."""

    path: np.ndarray
    status: str
    exact: bool
    time_s: float
    stats: dict[str, Any] = field(default_factory=dict)


class _MotionValidator(ob.MotionValidator):
    """Exact swept-disc test of a straight motion (no discretisation)."""

    def __init__(self, si: ob.SpaceInformation, seg: Callable[[float, float, float, float], bool]) -> None:
        super().__init__(si)
        self._seg = seg
        self.calls = 0
        self.invalid = 0

    def checkMotion(self, s1: Any, s2: Any) -> bool:  # noqa: N802 (OMPL's name)
        self.calls += 1
        ok = self._seg(s1[0], s1[1], s2[0], s2[1])
        if not ok:
            self.invalid += 1
        return ok


def _status_name(status: Any) -> str:
    return str(status.asString()).strip().lower().replace(" ", "_")


def _roadmap_solve(ss: og.SimpleSetup, planner: Any, si: ob.SpaceInformation,
                   ptc: ob.PlannerTerminationCondition, stop_first: bool) -> str:
    """Run PRM / PRM* from this thread; put the shortest roadmap path into the problem; OMPL's status name.

    A ``solve`` whose termination condition is already met adds the start and goal milestones and
    grows nothing (its solution-checking thread exits at once). Then rounds of ``growRoadmap``
    (:data:`_ROADMAP_GROW` milestones or a tenth of the roadmap) and ``expandRoadmap`` (half as
    many) run until the budget ``ptc`` ends, or, with ``stop_first``, until start and goal share a
    connected component (OMPL tags each exported vertex with its component). The path is the
    shortest one through the final roadmap, as OMPL's A* query would return. (A Python
    termination condition cannot go into OMPL's threaded ``solve``: the bindings keep the GIL, so
    its checker thread would deadlock on it.)
    """
    ss.solve(ob.timedPlannerTerminationCondition(-1.0))
    while True:
        pd = ob.PlannerData(si)
        planner.getPlannerData(pd)
        joined = pd.getStartVertex(0).getTag() == pd.getGoalVertex(0).getTag()
        if (joined and stop_first) or ptc():
            break
        n = max(_ROADMAP_GROW, planner.milestoneCount() // 10)
        for grow, k in ((planner.growRoadmapPtc, n), (planner.expandRoadmapPtc, n // 2)):
            target = planner.milestoneCount() + k
            grow(ob.plannerOrTerminationCondition(
                ptc, ob.PlannerTerminationCondition(lambda: planner.milestoneCount() >= target)))
    if not joined:
        return "timeout"
    ss.getProblemDefinition().addSolutionPath(og.PathGeometric(si, _shortest_roadmap_path(pd)))
    return "exact_solution"


def _shortest_roadmap_path(pd: ob.PlannerData) -> list[Any]:
    """States of the shortest start-goal path (Euclidean edge lengths) through an exported roadmap."""
    n = pd.numVertices()
    states = [pd.getVertex(i).getState() for i in range(n)]
    xy = np.array([[st[0], st[1]] for st in states])
    nbrs = [pd.getEdges(i) for i in range(n)]
    rows = np.repeat(np.arange(n), [len(e) for e in nbrs])
    cols = np.fromiter((j for e in nbrs for j in e), dtype=np.int64, count=len(rows))
    lengths = np.hypot(*(xy[rows] - xy[cols]).T)
    graph = csr_matrix((lengths, (rows, cols)), shape=(n, n))
    s, g = pd.getStartIndex(0), pd.getGoalIndex(0)
    _, pred = dijkstra(graph, indices=s, return_predecessors=True)
    order = [g]
    while order[-1] != s:
        order.append(int(pred[order[-1]]))
    return [states[i] for i in reversed(order)]


def solve(cw: ContinuousWorld, key: str, *, seed: int, time_s: float | None, max_checks: int | None,
          settings: dict[str, float | int], simplify: bool, checker: str = "raster",
          fcl_checker: FclChecker | None = None) -> OmplRun:
    """Plan from the world's start cell centre to its goal cell centre with OMPL planner ``key``.

    ``settings`` holds planner options: ``range`` (metres, 0 = OMPL's default), ``goal_bias``
    (RRT-family), ``stop_on_first`` (1: optimal planners stop at their first solution; they
    otherwise use the whole budget). ``simplify`` runs OMPL's path simplifier within the budget left
    (at least 10% of it) and reports the length before and after.
    """
    if key not in OMPL_PLANNERS:
        raise UnknownNameError(f"unknown OMPL planner {key!r}; known: {', '.join(OMPL_PLANNERS)}")
    cls_name, optimal = OMPL_PLANNERS[key]
    if not hasattr(og, cls_name):
        raise UnknownNameError(f"OMPL planner {cls_name} is not provided by the installed ompl bindings")
    if time_s is None and max_checks is None:
        raise ParameterError("an OMPL run needs a time budget or a cap on collision checks")
    if checker == "raster":
        point, seg = cw.point_free, cw.segment_free
    elif checker == "fcl":
        fc = fcl_checker or FclChecker(cw)
        point, seg = fc.point_free, fc.segment_free
    else:
        raise ParameterError(f"collision checker must be 'raster' or 'fcl', got {checker!r}")

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, 0.0)
    bounds.setHigh(0, cw.width)
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, cw.height)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    counter = [0]

    def valid(state: Any) -> bool:
        counter[0] += 1
        return point(state[0], state[1])

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    # The validator gets its own SpaceInformation: the bindings keep its constructor argument
    # alive, and handing it ``si`` (which owns the validator) makes a cycle nothing can free.
    mv = _MotionValidator(ob.SpaceInformation(space), seg)
    si.setMotionValidator(mv)

    world = cw.world
    start = space.allocState()
    goal = space.allocState()
    sx, sy = world.cell_to_xy(world.start)
    gx, gy = world.cell_to_xy(world.goal)
    start[0], start[1] = sx, sy
    goal[0], goal[1] = gx, gy
    ss.setStartAndGoalStates(start, goal)

    ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
    planner = getattr(og, cls_name)(si)
    rng = float(settings.get("range", 0.0))
    if rng > 0 and hasattr(planner, "setRange"):
        planner.setRange(rng)
    if hasattr(planner, "setGoalBias") and "goal_bias" in settings:
        planner.setGoalBias(float(settings["goal_bias"]))
    ss.setPlanner(planner)
    obj = ob.PathLengthOptimizationObjective(si)
    stop_first = bool(int(settings.get("stop_on_first", 0 if optimal else 1)))
    if stop_first:
        obj.setCostThreshold(ob.Cost(float("inf")))
    ss.setOptimizationObjective(obj)
    ss.setup()

    conds = []
    if time_s is not None:
        conds.append(ob.timedPlannerTerminationCondition(float(time_s)))
    if max_checks is not None:
        cap = int(max_checks)
        conds.append(ob.PlannerTerminationCondition(lambda v=mv: counter[0] + v.calls >= cap))
    ptc = conds[0] if len(conds) == 1 else ob.plannerOrTerminationCondition(conds[0], conds[1])

    fallbacks0 = cw.exact_fallbacks
    t0 = time.perf_counter()
    if key in _ROADMAP:
        name = _roadmap_solve(ss, planner, si, ptc, stop_first)
    else:
        name = _status_name(ss.solve(ptc))
    t_solve = time.perf_counter() - t0
    exact = bool(ss.haveExactSolutionPath())
    stats: dict[str, Any] = {"ompl_status": name, "ompl_planner": cls_name, "checker": checker}
    path = np.empty((0, 2))
    if ss.haveSolutionPath():
        p = ss.getSolutionPath()
        path = np.array([[s[0], s[1]] for s in p.getStates()], dtype=float)
        stats["length_before_simplify_m"] = float(p.length())
        if simplify and exact:
            left = (time_s - t_solve) if time_s is not None else 0.1
            t1 = time.perf_counter()
            ss.simplifySolution(max(left, 0.1 * (time_s or 1.0)))
            stats["simplify_time_s"] = time.perf_counter() - t1
            p = ss.getSolutionPath()
            path = np.array([[s[0], s[1]] for s in p.getStates()], dtype=float)
            stats["length_after_simplify_m"] = float(p.length())
    if key == "bitstar":
        # BIT*'s PlannerData export leaks a SpaceInformation in these bindings; use its counters
        stats.update(graph_vertices=None, graph_edges=None, iterations=int(planner.numIterations()),
                     batches=int(planner.numBatches()))
    else:
        pd = ob.PlannerData(si)
        ss.getPlannerData(pd)
        stats.update(graph_vertices=int(pd.numVertices()), graph_edges=int(pd.numEdges()))
        pd.clear()
        del pd
    stats.update(validity_checks=int(counter[0]), motion_checks=int(mv.calls),
                 invalid_motions=int(mv.invalid), solve_time_s=t_solve, seed=int(seed))
    stats["exact_fallbacks"] = int(cw.exact_fallbacks - fallbacks0)
    total = time.perf_counter() - t0
    # release the planner's internal structures (BIT* keeps references that otherwise outlive it)
    ss.clear()
    planner.clear()
    del ptc, conds, ss, planner, mv
    return OmplRun(path=path, status=name, exact=exact, time_s=total, stats=stats)
