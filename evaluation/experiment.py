"""Experiments declared in TOML: worlds × planners/agents × parameters × seeds.

File format (every key except ``name`` and at least one entry is optional)::

    name = "quick"                 # experiment name (letters, digits, - _ .); trapbench-out/NAME.md
    description = "one line"
    seed = 0                       # default first seed of every entry
    worlds = ["fig13", "env1"]     # world names as `trapbench worlds` resolves them
    plugins = ["mypkg.planners"]   # modules imported first (they may register worlds/planners)
    chunk = 10                     # classical seeds per work unit (load balancing only)
    sweep = "depth"                # the worlds are a sweep of this trap: parameter (evaluation.sweep);
                                   # without the key a sweep is detected when exactly one parameter varies

    [budget]                       # default budget of every planner entry
    time_s = 1.0
    steps = 20000

    [[planner]]                    # one classical planner configuration
    name = "rrtconnect"            # registry name (or "module:factory")
    label = "RRTConnect"           # how reports name it (default: name, plus params)
    params = { range = 5.0 }
    seeds = 10                     # N  -> seed, seed+1, ..., seed+N-1;  or an explicit list
    budget = { time_s = 0.5 }      # overrides keys of the default budget
    worlds = ["fig13"]             # overrides the experiment's worlds
    optional = false               # true: skip (with a notice) when the planner does not exist

    [[agent]]                      # one learned-agent configuration: a batch of agents per world
    algo = "dqn"                   # trainer name
    label = "DQN-RS"
    paper = "DQN-RS"               # the paper's Table 6 row to show beside ours
    agents = 100                   # agent seeds: seed .. seed+agents-1 (or `seeds = [...]`)
    batch = 25                     # agents trained together (default: all of them in one batch)
    settings = "competent"         # named learned-agent settings the config overrides (learned.settings)
    config = { reward = "cumulative", rs = "hard", episodes = 300 }

A *cell* is (world, configuration, seeds). A planner cell runs its seeds one after another; a
learned cell trains its agents in one batch (or, with ``batch``, in batches of that many agents:
smaller work units that run in parallel and resume separately; an agent's result then differs
from the one-batch result by float rounding only — batched matrix products of another shape
round differently and training amplifies it — so ``batch`` is part of the run key). Each seed of a cell is one *run* — one row of the
results store — keyed by a hash of everything that determines its result (world content,
configuration, seed), so rerunning an experiment skips the runs already stored, and two
experiments that share a run share its row.

Loading happens in two stages so that every mistake is reported before anything runs:
:func:`load_experiment` checks the file's structure and types (naming file and line where TOML
does), and :func:`validate` resolves every world (missing world files, bad world names) and
builds every planner and checks every agent config once (unknown names, bad values).
"""
from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.resources
import json
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from worldgen.errors import FileFormatError, ParameterError, TrapbenchError, UnknownNameError
from worldgen.planning import Budget

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_TOP_KEYS = {"name", "description", "seed", "worlds", "plugins", "chunk", "budget", "planner", "agent", "sweep"}
_PLANNER_KEYS = {"name", "label", "params", "seeds", "seed", "budget", "worlds", "optional", "paper"}
_AGENT_KEYS = {"algo", "label", "paper", "agents", "seeds", "seed", "config", "budget", "worlds", "optional",
               "batch", "settings"}
_BUDGET_KEYS = {"time_s", "steps"}
MAX_SEEDS = 100_000


@dataclass(frozen=True)
class Entry:
    """One planner or agent configuration of an experiment (an ``[[planner]]`` or ``[[agent]]`` table)."""

    kind: str                      # "planner" or "agent"
    name: str                      # planner registry name, or the agent's trainer (algo)
    label: str
    params: dict[str, Any]         # planner parameters, or the agent config
    seeds: tuple[int, ...]
    budget: Budget
    worlds: tuple[str, ...]
    optional: bool = False
    paper: str | None = None
    index: int = 0                 # position among the experiment's entries
    batch: int | None = None       # agents trained together (None: all seeds in one batch)

    def config(self) -> dict[str, Any]:
        """Everything about the entry that determines a run's result, except world and seed.

        For an agent this includes the trainer's fully resolved settings (defaults and trainer
        revision, when its backend reports them), so changing a default invalidates stored runs.
        """
        out = {"kind": self.kind, "name": self.name, "params": self.params,
               "budget": {"time_s": self.budget.time_s, "steps": self.budget.steps}}
        if self.kind == "planner":
            from .planner_registry import planner_key_parts

            out["params"], changed = planner_key_parts(self.name, self.params)
            if changed:
                out["changed_defaults"] = changed
        if self.kind == "agent":
            from learned.settings import key_params

            out["params"] = key_params(self.params)
            if self.batch is not None:
                out["batch"] = self.batch
            resolved = _resolved_agent_config(self.name, self.params)
            if resolved is not None:
                out["resolved"] = resolved
        return out

    def config_hash(self) -> str:
        return stable_hash(self.config())


@dataclass(frozen=True)
class Cell:
    """A unit of work: one entry on one world for some of its seeds."""

    entry: Entry
    world: str                     # world spec as written in the experiment
    world_hash: str                # the world's content hash (set by validate)
    seeds: tuple[int, ...]

    @property
    def key(self) -> str:
        """Identifies the (world, configuration) pair, whatever the seeds."""
        return stable_hash({"world": self.world, "world_hash": self.world_hash, "config": self.entry.config()})

    def run_key(self, seed: int) -> str:
        """The store's primary key of one run of this cell."""
        return run_key(self.entry, self.world, self.world_hash, seed)

    @property
    def title(self) -> str:
        return f"{self.entry.label} on {self.world}"


@dataclass
class Experiment:
    """A parsed experiment file."""

    name: str
    description: str
    worlds: tuple[str, ...]
    entries: list[Entry]
    plugins: tuple[str, ...] = ()
    chunk: int = 10
    source: str = ""               # the TOML text as read
    path: str | None = None        # where it came from (preset name or file path)
    world_hashes: dict[str, str] = field(default_factory=dict)   # filled by validate()
    skipped: list[str] = field(default_factory=list)             # notices for optional entries left out
    sweep: str | None = None       # the trap: parameter the worlds sweep (the `sweep` key), if declared

    @property
    def config_hash(self) -> str:
        return hashlib.sha256(self.source.encode()).hexdigest()[:16]

    def all_worlds(self) -> list[str]:
        seen: dict[str, None] = {}
        for e in self.entries:
            for w in e.worlds:
                seen.setdefault(w, None)
        return list(seen)

    def cells(self, *, validated: bool = True) -> list[Cell]:
        """Expand into work units: planner entries split into chunks of ``chunk`` seeds, agents into
        batches of ``batch`` (default: whole)."""
        if validated and not self.world_hashes:
            raise TrapbenchError(f"experiment {self.name!r}: validate() it before expanding it into cells")
        out: list[Cell] = []
        for e in self.entries:
            for w in e.worlds:
                wh = self.world_hashes.get(w, "")
                size = (e.batch or len(e.seeds)) if e.kind == "agent" else self.chunk
                for i in range(0, len(e.seeds), size):
                    out.append(Cell(e, w, wh, e.seeds[i:i + size]))
        return out

    def n_runs(self) -> int:
        return sum(len(e.seeds) * len(e.worlds) for e in self.entries)

    def only_worlds(self, worlds: list[str]) -> Experiment:
        """The same experiment (same name, source and stored definition) with only the cells of ``worlds``.

        For running a long experiment world by world (``trapbench run --world W``); the runs it stores
        are the full experiment's, so a later run of the whole file skips them."""
        known = self.all_worlds()
        unknown = [w for w in worlds if w not in known]
        if unknown or not worlds:
            raise ParameterError(f"experiment {self.name!r}: --world {', '.join(map(repr, unknown)) or '(none given)'} "
                                 f"is not among its worlds ({', '.join(known)})")
        entries = [replace(e, worlds=tuple(w for w in e.worlds if w in worlds)) for e in self.entries]
        return replace(self, entries=[e for e in entries if e.worlds])


@functools.lru_cache(maxsize=None)
def _resolved_cached(algo: str, params_json: str) -> dict[str, Any] | None:
    from .registries import NotAvailableError, _backend

    try:
        backend = _backend(algo)
    except NotAvailableError:
        return None
    resolve = getattr(backend, "resolved", None)
    return None if resolve is None else resolve(json.loads(params_json))


def _resolved_agent_config(algo: str, params: dict[str, Any]) -> dict[str, Any] | None:
    return _resolved_cached(algo, json.dumps(params, sort_keys=True))


def stable_hash(obj: Any) -> str:
    """Short SHA-256 of the canonical JSON of ``obj`` (sorted keys, no whitespace)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str).encode()).hexdigest()[:20]


def run_key(entry: Entry, world: str, world_hash: str, seed: int) -> str:
    """Key of one run: a hash of the world (spec and content), the entry's configuration and the seed."""
    return stable_hash({"world": world, "world_hash": world_hash, "config": entry.config(), "seed": int(seed)})


# --------------------------------------------------------------------------------------------
# presets and loading


def preset_names() -> list[str]:
    """Names of the built-in presets (TOML files shipped in ``evaluation/presets``)."""
    root = importlib.resources.files("evaluation") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def preset_text(name: str) -> str:
    root = importlib.resources.files("evaluation") / "presets"
    res = root / f"{name}.toml"
    if not res.is_file():
        raise UnknownNameError(f"unknown preset {name!r}; presets: {', '.join(preset_names())} (or give a .toml file)")
    return res.read_text(encoding="utf-8")


def load_experiment(preset_or_file: str) -> Experiment:
    """Read a preset by name or an experiment file by path, and check its structure."""
    p = Path(preset_or_file)
    if p.suffix == ".toml" or p.exists() or "/" in preset_or_file:
        if not p.is_file():
            raise FileFormatError(p, None, "experiment file not found")
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise FileFormatError(p, None, f"cannot read: {exc}") from None
        return parse_experiment(text, str(p))
    return parse_experiment(preset_text(preset_or_file), f"preset {preset_or_file}")


def parse_experiment(text: str, source: str = "<experiment>") -> Experiment:
    """Parse experiment TOML text; raises :class:`FileFormatError` naming ``source`` on any mistake."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"\(at line (\d+)", str(exc))
        line = int(m.group(1)) if m else (text.count("\n") + 1 if "end of document" in str(exc) else None)
        msg = re.sub(r" \(at (line \d+, column \d+|end of document)\)", "", str(exc))
        raise FileFormatError(source, line, f"invalid TOML: {msg}") from None

    def bad(msg: str, key: str | None = None) -> FileFormatError:
        return FileFormatError(source, _line_of(text, key) if key else None, msg)

    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise bad(f"unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(_TOP_KEYS))}", unknown[0])
    name = doc.get("name")
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise bad("`name` must be a string of letters, digits, '.', '-' or '_'", "name")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise bad("`description` must be a string", "description")
    base_seed = _int(doc.get("seed", 0), "seed", bad, min_value=0)
    chunk = _int(doc.get("chunk", 10), "chunk", bad, min_value=1)
    worlds = _str_list(doc.get("worlds", []), "worlds", bad)
    plugins = _str_list(doc.get("plugins", []), "plugins", bad)
    default_budget = _budget(doc.get("budget", {}), "budget", bad, Budget())
    sweep = doc.get("sweep")
    if sweep is not None:
        from .sweep import SWEEP_KEYS

        if not isinstance(sweep, str) or sweep not in SWEEP_KEYS:
            raise bad(f"`sweep` must name a trap: parameter ({', '.join(SWEEP_KEYS)}), got {sweep!r}", "sweep")

    entries: list[Entry] = []
    for kind, table, keys in (("planner", "planner", _PLANNER_KEYS), ("agent", "agent", _AGENT_KEYS)):
        raw = doc.get(table, [])
        if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
            raise bad(f"`{table}` must be an array of tables ([[{table}]])", table)
        for i, t in enumerate(raw):
            where = f"[[{table}]] #{i + 1}"
            unknown = sorted(set(t) - keys)
            if unknown:
                raise bad(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(keys))}", unknown[0])
            name_key = "name" if kind == "planner" else "algo"
            ename = t.get(name_key)
            if not isinstance(ename, str) or not ename.strip():
                raise bad(f"{where}: `{name_key}` (a non-empty string) is required", table)
            params_key = "params" if kind == "planner" else "config"
            params = t.get(params_key, {})
            if not isinstance(params, dict):
                raise bad(f"{where}: `{params_key}` must be a table of key = value", params_key)
            for k, v in params.items():
                if not isinstance(v, (str, int, float, bool)):
                    raise bad(f"{where}: {params_key}.{k} must be a string, number or boolean, got {type(v).__name__}", k)
            if kind == "agent" and "settings" in t:
                if not isinstance(t["settings"], str) or "settings" in params:
                    raise bad(f"{where}: `settings` must be a name (paper, competent), given once", "settings")
                params = {"settings": t["settings"], **params}
            seed0 = _int(t.get("seed", base_seed), f"{where}: seed", bad, min_value=0)
            count_key = "seeds" if kind == "planner" or "agents" not in t else "agents"
            if kind == "agent" and "agents" in t and "seeds" in t:
                raise bad(f"{where}: give `agents` (a count) or `seeds` (a list), not both", "agents")
            seeds = _seeds(t.get(count_key, 1), seed0, f"{where}: {count_key}", bad)
            budget = _budget(t.get("budget", {}), f"{where}: budget", bad, default_budget)
            ew = _str_list(t["worlds"], f"{where}: worlds", bad) if "worlds" in t else worlds
            if not ew:
                raise bad(f"{where}: no worlds (set the experiment's `worlds` or the entry's)", "worlds")
            label = t.get("label", _default_label(ename, params))
            if not isinstance(label, str) or not label:
                raise bad(f"{where}: `label` must be a non-empty string", "label")
            optional = t.get("optional", False)
            if not isinstance(optional, bool):
                raise bad(f"{where}: `optional` must be true or false", "optional")
            paper = t.get("paper")
            if paper is not None and not isinstance(paper, str):
                raise bad(f"{where}: `paper` must be a string", "paper")
            batch = None
            if "batch" in t:
                batch = _int(t["batch"], f"{where}: batch", bad, min_value=1)
            entries.append(Entry(kind, ename.strip(), label, dict(params), seeds, budget, tuple(ew),
                                 optional, paper, len(entries), batch))
    if not entries:
        raise bad("no [[planner]] or [[agent]] entries")
    labels = [e.label for e in entries]
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise bad(f"duplicate label(s) {', '.join(dup)}: give each entry its own `label`", "label")
    return Experiment(name, description, tuple(worlds), entries, tuple(plugins), chunk, text, source, sweep=sweep)


def _line_of(text: str, key: str | None) -> int | None:
    if not key:
        return None
    pat = re.compile(rf"^\s*(\[\[?{re.escape(key)}\]?\]|{re.escape(key)}\s*=)|[{{,]\s*{re.escape(key)}\s*=")
    for i, line in enumerate(text.splitlines(), 1):
        if pat.search(line):
            return i
    return None


def _int(v: Any, what: str, bad: Any, *, min_value: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise bad(f"{what} must be an integer, got {v!r}", what.split(": ")[-1])
    if min_value is not None and v < min_value:
        raise bad(f"{what} must be at least {min_value}, got {v}", what.split(": ")[-1])
    return v


def _str_list(v: Any, what: str, bad: Any) -> list[str]:
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not all(isinstance(x, str) and x.strip() for x in v):
        raise bad(f"`{what}` must be a list of non-empty strings", what.split(": ")[-1])
    return [x.strip() for x in v]


def _seeds(v: Any, seed0: int, what: str, bad: Any) -> tuple[int, ...]:
    key = what.split(": ")[-1]
    if isinstance(v, list):
        if not v or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v):
            raise bad(f"{what} must be a positive count or a non-empty list of non-negative integers", key)
        if len(set(v)) != len(v):
            raise bad(f"{what} lists a seed twice", key)
        return tuple(v)
    n = _int(v, what, bad, min_value=1)
    if n > MAX_SEEDS:
        raise bad(f"{what}: at most {MAX_SEEDS}", key)
    return tuple(range(seed0, seed0 + n))


def _budget(v: Any, what: str, bad: Any, base: Budget) -> Budget:
    if not isinstance(v, dict):
        raise bad(f"`{what}` must be a table with time_s and/or steps", "budget")
    unknown = sorted(set(v) - _BUDGET_KEYS)
    if unknown:
        raise bad(f"{what}: unknown key(s) {', '.join(unknown)}; known: time_s, steps", "budget")
    t, s = base.time_s, base.steps
    if "time_s" in v:
        x = v["time_s"]
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not (x > 0) or x == float("inf"):
            raise bad(f"{what}.time_s must be a positive number of seconds, got {x!r}", "time_s")
        t = float(x)
    if "steps" in v:
        s = _int(v["steps"], f"{what}.steps", bad, min_value=1)
    return Budget(t, s)


def _default_label(name: str, params: dict[str, Any]) -> str:
    if not params:
        return name
    return name + "(" + ",".join(f"{k}={v}" for k, v in sorted(params.items())) + ")"


# --------------------------------------------------------------------------------------------
# validation against what exists


def import_plugins(plugins: tuple[str, ...] | list[str]) -> None:
    """Import the experiment's plugin modules (they register worlds or planners on import)."""
    for mod in plugins:
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            raise UnknownNameError(f"plugin module {mod!r} cannot be imported: {exc}") from None


def validate(exp: Experiment) -> Experiment:
    """Resolve every world and check every planner and agent configuration; drop unavailable optional entries.

    Raises the toolkit's own errors naming the entry and the problem. Fills ``exp.world_hashes``.
    """
    from .registries import NotAvailableError, check_entry  # they import planners and trainers: keep parsing light
    from .world_context import world_context

    import_plugins(exp.plugins)
    kept: list[Entry] = []
    problems: list[str] = []
    for e in exp.entries:
        where = f"{exp.path or exp.name}: [[{e.kind}]] {e.label!r}"
        try:
            check_entry(e)
        except NotAvailableError as exc:
            if e.optional:
                exp.skipped.append(f"{e.label}: skipped, {exc}")
                continue
            problems.append(f"{where}: {exc}")
            continue
        except TrapbenchError as exc:
            problems.append(f"{where}: {exc}")
            continue
        kept.append(e)
    if problems:
        raise UnknownNameError(problems[0] if len(problems) == 1 else
                               f"{len(problems)} problems: " + "; ".join(problems))
    exp.entries = kept
    if not kept:
        raise ParameterError(f"{exp.path or exp.name}: nothing to run ({'; '.join(exp.skipped)})")
    for w in exp.all_worlds():
        try:
            exp.world_hashes[w] = world_context(w).world.content_hash()
        except TrapbenchError as exc:
            raise type(exc)(f"{exp.path or exp.name}: world {w!r}: {exc}") if not isinstance(exc, FileFormatError) \
                else exc from None
    if exp.sweep is not None:
        from .sweep import detect_sweep

        try:
            detect_sweep(exp.all_worlds(), exp.sweep)
        except ParameterError as exc:
            raise ParameterError(f"{exp.path or exp.name}: {exc}") from None
    return exp


def same_definition(source_a: str | None, hash_a: str | None, source_b: str | None, hash_b: str | None) -> bool:
    """Whether two stored experiment definitions are one: the same source hash, or the same parsed
    TOML (a comment or layout change is not a change). The runner and the store merge share it."""
    if hash_a is not None and hash_a == hash_b:
        return True
    try:
        return tomllib.loads(source_a or "") == tomllib.loads(source_b or "")
    except tomllib.TOMLDecodeError:
        return False


def check_replaces(exp: Experiment, stored: dict[str, Any] | None, replace: bool) -> None:
    """Refuse to run ``exp`` under a name whose stored definition differs, unless ``replace``.

    ``stored`` is the store's row of the same name (``Store.experiment``). Definitions are compared
    as parsed TOML, so a comment or layout change is not a change; a changed one would silently
    replace the stored definition and rewrite its report from other runs.
    """
    if stored is None or replace:
        return
    if not same_definition(stored.get("source"), stored.get("config_hash"), exp.source, exp.config_hash):
        raise ParameterError(f"experiment {exp.name!r} is stored with another definition (from "
                             f"{stored.get('origin') or 'an unknown source'}); rename it, use another --db, or "
                             f"give --replace to replace the stored definition")
