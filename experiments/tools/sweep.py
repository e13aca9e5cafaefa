"""``gradedge sweep``: grid, random and Optuna searches over config keys, run on Dask.

A sweep spec is a TOML file with one ``[sweep]`` table::

    [sweep]
    scene = "small"            # or log = "path/to/log"; or config = "base.toml" (scene/log override it)
    seeds = [0, 1]             # each parameter point runs once per seed (default: the base config's seed)
    set = ["experiment.chance_draws=50"]   # --set strings applied to the base config
    best = "ratio_gain_all"    # the metric that picks best.toml (any dotted key of metrics.json)
    direction = "maximize"     # or "minimize"

    [sweep.grid]               # every combination of the lists
    "detector.gate" = [6.0, 16.0]

    # or instead of [sweep.grid]:
    [sweep.random]             # n points drawn from default_rng(seed), one key after the other
    n = 20
    seed = 0
    "detector.gate" = {low = 4.0, high = 25.0, log = false}   # ints for both ends: an integer range
    "features.side" = ["near", "far"]                          # a list: one of the choices

    # or:
    [sweep.optuna]             # TPESampler(seed=seed); objective = mean over seeds
    n_trials = 20
    objective = "ratio_gain_all"
    direction = "maximize"
    seed = 0
    batch = 4                  # trials asked before the first is told (in flight at once)
    "detector.gate" = {low = 4.0, high = 25.0}

Swept keys are dotted config keys (``detector.gate``, ``ladar.noise.sigma0``,
``experiment.chance_draws``, ``detector.params.X``), quoted or written as nested
tables.  A *trial* is one parameter point at one seed: the base config with
``--set KEY=VALUE`` of each swept value and ``experiment.seed`` applied
(:func:`experiments.config.apply_sets`, so values are typed and validated like the
TOML and a bad key fails before any work).  Its id is the first 12 hex digits of
the SHA-1 of its resolved config's TOML text.

Execution (:func:`run_sweep`)
-----------------------------
Scans are simulated once per (scene, seed, ladar config): one *simulate* task per
such group, and one *trial* task per trial that takes the group's scans as a Dask
future.  Dask then runs the trial tasks of one group on every worker (the scans,
0.2–0.5 MB pickled per group for the shipped scenes, move once to each worker
that needs them), instead of one task per
group that would leave workers idle whenever there are fewer groups than workers
(the common case: a handful of seeds, many detector values).  A log sweep reads
the log in each trial (nothing is simulated).  With no client (``--workers 0``)
the same tasks run in this process, each group simulated once.

Each finished trial is appended to ``trials.csv`` at once (as futures complete);
a rerun into the same folder runs only the trials whose id is not there.  At the
end: ``summary.csv`` (mean, std and count over seeds per point), one plot per
headline metric, ``best.toml`` (a full config for ``gradedge repeatability
--config``), ``spec.toml`` and ``run.json``.

The ``objective`` column is the trial's value of the sweep's objective (``[sweep]
best`` or ``[sweep.optuna] objective``, default ``ratio_gain_all``); a ratio whose
chance level no draw reached (``None`` in metrics.json) takes its 95 % lower bound
``<metric>_gt`` there, as :mod:`benchmarks.gate` does.

Optuna trials are asked and told by this process only, ``batch`` at a time: the
batch's trials run in parallel and are told in the order asked, so the sequence of
points depends on the sampler seed and ``batch`` alone, never on the workers or on
timing; a rerun replays the finished trials from ``trials.csv`` to the same state.
"""

from __future__ import annotations

import csv
import hashlib
import math
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from gradedge.experiments.config import ConfigError, ExperimentConfig, _toml_value, apply_sets, dump_toml, load_config, \
    read_toml

__all__ = ["SweepError", "Param", "SweepSpec", "Trial", "SweepResult", "HEADLINE_METRICS", "load_spec",
           "spec_from_dict", "expand_trials", "resolve_trial", "trial_id", "run_sweep", "open_client", "simulate_group",
           "simulate_task", "evaluate_trial", "trial_task", "add_parser", "cmd_sweep"]

#: The metrics of trials.csv and summary.csv (dotted keys of metrics.json).
HEADLINE_METRICS = ("gain_all", "ratio_gain_all", "chance_gain_all", "gain_at_least_two", "repeated_all",
                    "null_repeated_all", "truth.precision", "truth.recall")

MODES = ("grid", "random", "optuna")
DEFAULT_OBJECTIVE = "ratio_gain_all"
EXTRA = "pip install 'gradedge[sweep]'"


class SweepError(ConfigError):
    """A sweep spec that cannot be run, or a results folder of another sweep."""


# --------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class Param:
    """One swept key: a list of ``choices`` (grid values or random choices) or a
    range ``[low, high]`` (uniform, or log-uniform with ``log``; integers when both
    ends are)."""

    key: str
    choices: tuple | None = None
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False

    @property
    def integer(self) -> bool:
        return isinstance(self.low, int) and isinstance(self.high, int)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (module docstring)."""

    mode: str
    params: tuple
    seeds: tuple
    base: dict                      # the base config's resolved tables (--set applied)
    log: bool = False               # a log sweep (LogRunConfig) rather than a simulated one
    sets: tuple = ()
    n: int = 0                      # random: points; optuna: trials
    sampler_seed: int = 0
    objective: str = DEFAULT_OBJECTIVE
    direction: str = "maximize"
    batch: int = 4
    source: str | None = None
    text: str | None = None         # the spec file's text, copied into the results folder

    @property
    def keys(self) -> tuple:
        return tuple(p.key for p in self.params)

    @property
    def n_trials(self) -> int:
        """Trials (points × seeds) the sweep runs, duplicates of random draws counted."""
        if self.mode == "grid":
            return math.prod(len(p.choices) for p in self.params) * len(self.seeds)
        return self.n * len(self.seeds)


_SWEEP_KEYS = {"scene", "log", "config", "seeds", "set", "best", "direction", *MODES}
_MODE_OPTIONS = {"grid": {}, "random": {"n", "seed"}, "optuna": {"n_trials", "objective", "direction", "seed", "batch"}}
_RANGE_KEYS = {"low", "high", "log"}


def _err(source, where, message):
    return SweepError(message, file=source, table=where)


def _is_range(value) -> bool:
    return isinstance(value, dict) and bool(value) and set(value) <= _RANGE_KEYS and ("low" in value or "high" in value)


def _flatten(body: dict, prefix: str = "", ranges: bool = False) -> list:
    """(dotted key, value) of a table whose keys may be quoted dotted keys or nested tables."""
    out = []
    for key, value in body.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and not (ranges and _is_range(value)):
            out.extend(_flatten(value, f"{name}.", ranges))
        else:
            out.append((name, value))
    return out


def _int(value, source, where, key, lo):
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise SweepError(f"expected an integer >= {lo}, got {value!r}", file=source, table=where, key=key)
    return value


def _parse_param(key, value, mode, source, where) -> Param:
    if mode == "grid":
        if not isinstance(value, list):
            raise SweepError(f"expected a list of values, got {value!r}", file=source, table=where, key=key)
        if not value:
            raise SweepError("empty list of values", file=source, table=where, key=key)
        if len({_toml_value(v) for v in value}) != len(value):
            raise SweepError(f"a value is repeated in {value!r}", file=source, table=where, key=key)
        return Param(key, choices=tuple(value))
    if isinstance(value, list):
        if not value:
            raise SweepError("empty list of choices", file=source, table=where, key=key)
        return Param(key, choices=tuple(value))
    if not _is_range(value):
        raise SweepError(f"expected a range {{low = ..., high = ..., log = false}} or a list of choices, got "
                         f"{value!r}", file=source, table=where, key=key)
    low, high, log = value.get("low"), value.get("high"), value.get("log", False)
    for name, v in (("low", low), ("high", high)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SweepError(f"range {name}: expected a finite number, got {v!r}", file=source, table=where, key=key)
    if not isinstance(log, bool):
        raise SweepError(f"range log: expected true or false, got {log!r}", file=source, table=where, key=key)
    if not low < high:
        raise SweepError(f"range: expected low < high, got {low!r} and {high!r}", file=source, table=where, key=key)
    if log and low <= 0:
        raise SweepError(f"a log range needs low > 0, got {low!r}", file=source, table=where, key=key)
    if not (isinstance(low, int) and isinstance(high, int)):
        low, high = float(low), float(high)
    return Param(key, low=low, high=high, log=log)


def _base(sweep: dict, sets: tuple, source) -> tuple[dict, bool]:
    """The base config tables and whether it is a log run."""
    config, scene, log = sweep.get("config"), sweep.get("scene"), sweep.get("log")
    for key, value in (("config", config), ("scene", scene), ("log", log)):
        if value is not None and (not isinstance(value, str) or not value):
            raise SweepError(f"expected a name or path, got {value!r}", file=source, table="sweep", key=key)
    if scene is not None and log is not None:
        raise SweepError("scene and log exclude each other: a log brings its own scans", file=source, table="sweep")
    data = read_toml(config) if config is not None else {}
    if log is not None or "log" in data or "windows" in data:
        from gradedge.experiments.sources.log_config import load_log_config

        run = load_log_config(config, sets)
        if log is not None:
            run = run.replace(log=log)
        if run.log is None:
            raise SweepError("a log sweep needs [sweep] log or a [log] path in its config", file=source,
                             table="sweep")
        return run.to_dict(), True
    cfg = load_config(config, list(sets) + ([f"experiment.scene={_toml_value(scene)}"] if scene else []))
    return cfg.to_dict(), False


def _resolve(base: dict, log: bool, sets) -> dict:
    """The resolved config tables of ``base`` with ``sets`` applied (validated)."""
    if log:
        from gradedge.experiments.sources.log_config import LogRunConfig

        return LogRunConfig.from_dict(apply_sets(base, sets), source="--set").to_dict()
    cfg = ExperimentConfig.from_dict(apply_sets(base, sets), source="--set")
    cfg.ladar_config()
    return cfg.to_dict()


def _set_text(key, value) -> str:
    return f"{key}={_toml_value(value)}"


def spec_from_dict(data: dict, source: str | None = None, text: str | None = None) -> SweepSpec:
    """A :class:`SweepSpec` from the tables of a spec file; :class:`SweepError` (a
    ConfigError) naming the file, table and key for anything wrong."""
    for table in data:
        if table != "sweep":
            raise _err(source, table, "unknown table; a sweep spec has one table, [sweep]")
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        raise _err(source, None, "expected a [sweep] table")
    for key in sweep:
        if key not in _SWEEP_KEYS:
            raise SweepError(f"unknown key; expected one of {', '.join(sorted(_SWEEP_KEYS))}", file=source,
                             table="sweep", key=key)
    modes = [m for m in MODES if m in sweep]
    if len(modes) != 1:
        raise _err(source, "sweep", f"expected exactly one of [sweep.grid], [sweep.random], [sweep.optuna], got "
                                    f"{', '.join(modes) or 'none'}")
    mode = modes[0]
    where = f"sweep.{mode}"
    body = sweep[mode]
    if not isinstance(body, dict):
        raise _err(source, where, "expected a table")
    sets = sweep.get("set", [])
    if isinstance(sets, str):
        sets = [sets]
    if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
        raise SweepError(f"expected a list of KEY=VALUE strings, got {sets!r}", file=source, table="sweep", key="set")
    sets = tuple(sets)
    try:
        base, log = _base(sweep, sets, source)
    except SweepError:
        raise
    except ConfigError as exc:
        raise SweepError(f"base config: {exc}", file=source, table="sweep") from None

    options = {k: v for k, v in body.items() if k in _MODE_OPTIONS[mode]}
    items = _flatten({k: v for k, v in body.items() if k not in _MODE_OPTIONS[mode]}, ranges=mode != "grid")
    if not items:
        raise _err(source, where, f"empty {mode}: no key to sweep")
    params = []
    for key, value in items:
        parts = key.split(".")
        if len(parts) < 2 or any(not p for p in parts):
            raise SweepError("not a dotted config key (TABLE.KEY, such as detector.gate)" if mode == "grid" else
                             f"unknown option or not a dotted config key; options: "
                             f"{', '.join(sorted(_MODE_OPTIONS[mode]))}; keys: TABLE.KEY such as detector.gate",
                             file=source, table=where, key=key)
        if key == "experiment.seed":
            raise SweepError("seeds are swept by [sweep] seeds, not as a key", file=source, table=where, key=key)
        if log and parts[0] == "log" and parts[1] == "path":
            raise SweepError("the log of a sweep is [sweep] log", file=source, table=where, key=key)
        param = _parse_param(key, value, mode, source, where)
        # a bad key or value fails here, before any work (every grid value; a range's two ends)
        samples = param.choices if param.choices is not None else (param.low, param.high)
        for sample in samples:
            try:
                _resolve(base, log, [_set_text(key, sample)])
            except ConfigError as exc:
                raise SweepError(f"{key} = {_toml_value(sample)}: {exc}", file=source, table=where) from None
        params.append(param)

    seeds = sweep.get("seeds")
    if seeds is None:
        seeds = [base["experiment"]["seed"]]
    if not isinstance(seeds, list) or not seeds:
        raise SweepError(f"expected a non-empty list of seeds, got {seeds!r}", file=source, table="sweep",
                         key="seeds")
    for s in seeds:
        _int(s, source, "sweep", "seeds", 0)
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"a seed is repeated in {seeds!r}", file=source, table="sweep", key="seeds")

    objective = sweep.get("best", DEFAULT_OBJECTIVE)
    direction = sweep.get("direction", "maximize")
    kwargs = {}
    if mode == "random":
        kwargs["n"] = _int(options.get("n", 10), source, where, "n", 1)
        kwargs["sampler_seed"] = _int(options.get("seed", 0), source, where, "seed", 0)
    elif mode == "optuna":
        kwargs["n"] = _int(options.get("n_trials", 20), source, where, "n_trials", 1)
        kwargs["sampler_seed"] = _int(options.get("seed", 0), source, where, "seed", 0)
        kwargs["batch"] = _int(options.get("batch", 4), source, where, "batch", 1)
        if "best" in sweep and "objective" in options and options["objective"] != sweep["best"]:
            raise _err(source, "sweep", "best and [sweep.optuna] objective differ: set one")
        objective = options.get("objective", objective)
        direction = options.get("direction", direction)
        for p in params:
            bad = [c for c in (p.choices or ()) if c is not None and not isinstance(c, (bool, int, float, str))]
            if bad:
                raise SweepError(f"optuna choices must be numbers, strings or booleans, got {bad[0]!r}",
                                 file=source, table=where, key=p.key)
    parts = objective.split(".") if isinstance(objective, str) else []
    if not parts or not all(p.replace("_", "").isalnum() for p in parts):
        raise SweepError(f"expected a dotted metric of metrics.json such as ratio_gain_all, got {objective!r}",
                         file=source, table=where if mode == "optuna" else "sweep",
                         key="objective" if mode == "optuna" else "best")
    if direction not in ("maximize", "minimize"):
        raise SweepError(f"expected 'maximize' or 'minimize', got {direction!r}", file=source,
                         table=where if mode == "optuna" and "direction" in options else "sweep", key="direction")
    return SweepSpec(mode=mode, params=tuple(params), seeds=tuple(seeds), base=base, log=log, sets=sets,
                     objective=objective, direction=direction, source=source, text=text, **kwargs)


def load_spec(path) -> SweepSpec:
    """Read and validate a sweep spec file (module docstring)."""
    path = Path(path)
    data = read_toml(path)
    return spec_from_dict(data, source=str(path), text=path.read_text(encoding="utf-8"))


# --------------------------------------------------------------------------- trials
@dataclass(frozen=True)
class Trial:
    """One parameter point at one seed, resolved to a full config."""

    trial_id: str
    point: tuple                    # ((key, value), ...) in the spec's key order
    seed: int
    config: dict                    # resolved config tables (TOML-ready)
    log: bool = False

    @property
    def group(self) -> str | None:
        """What the scans depend on (scene, seed, ladar): trials with one group share
        one simulation.  None for a log run."""
        if self.log:
            return None
        e = self.config["experiment"]
        return dump_toml({"experiment": {"scene": e["scene"], "seed": e["seed"]}, "ladar": self.config["ladar"]})


def trial_id(config: dict) -> str:
    """12 hex digits of the SHA-1 of the resolved config's TOML text."""
    return hashlib.sha1(dump_toml(config).encode("utf-8")).hexdigest()[:12]


def resolve_trial(spec: SweepSpec, point, seed: int) -> Trial:
    """The trial of ``point`` (``((key, value), ...)``) at ``seed``."""
    point = tuple(point)
    sets = [_set_text(k, v) for k, v in point] + [f"experiment.seed={int(seed)}"]
    try:
        config = _resolve(spec.base, spec.log, sets)
    except ConfigError as exc:
        raise SweepError(f"trial {', '.join(sets)}: {exc}", file=spec.source) from None
    return Trial(trial_id(config), point, int(seed), config, spec.log)


def _draw(param: Param, rng):
    if param.choices is not None:
        return param.choices[int(rng.integers(len(param.choices)))]
    if param.integer:
        if param.log:
            return int(min(param.high, max(param.low, round(math.exp(rng.uniform(math.log(param.low),
                                                                                 math.log(param.high)))))))
        return int(rng.integers(param.low, param.high + 1))
    if param.log:
        return float(math.exp(rng.uniform(math.log(param.low), math.log(param.high))))
    return float(rng.uniform(param.low, param.high))


def _points(spec: SweepSpec) -> list:
    import itertools

    import numpy as np

    if spec.mode == "grid":
        return [tuple(zip(spec.keys, values)) for values in itertools.product(*(p.choices for p in spec.params))]
    if spec.mode == "random":
        rng = np.random.default_rng(spec.sampler_seed)
        return [tuple((p.key, _draw(p, rng)) for p in spec.params) for _ in range(spec.n)]
    raise SweepError("optuna points are asked one batch at a time while the sweep runs (run_sweep)",
                     file=spec.source, table="sweep.optuna")


def expand_trials(spec: SweepSpec) -> list[Trial]:
    """Every trial of a grid or random sweep, point by point and seed by seed within a
    point; a trial drawn twice (random) is listed once."""
    out, seen = [], set()
    for point in _points(spec):
        for seed in spec.seeds:
            t = resolve_trial(spec, point, seed)
            if t.trial_id not in seen:
                seen.add(t.trial_id)
                out.append(t)
    return out


# --------------------------------------------------------------------------- tasks (run on the workers)
_MISSING = object()


def _lookup(metrics: dict, key: str):
    node = metrics
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _objective_value(metrics: dict, key: str):
    """The objective of a trial: the metric, or its lower bound ``<key>_gt`` when the
    metric is undefined (a ratio to a chance level no draw reached)."""
    value = _lookup(metrics, key)
    if value is None:
        bound = _lookup(metrics, key + "_gt")
        value = None if bound is _MISSING else bound
    return value


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    line = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return line if len(line) <= 300 else line[:297] + "..."


@lru_cache(maxsize=8)
def _scene(name: str):
    """A worker loads each scene once."""
    import gradedge.scenes as scenes

    return scenes.load(name)


def simulate_group(config: dict):
    """The scans (and truth visibility) of a trial's group, ``(scans, visible, seconds)``."""
    from gradedge.experiments.sources.simulated import simulate_scans

    t0 = time.perf_counter()
    cfg = ExperimentConfig.from_dict(config)
    scans, visible = simulate_scans(_scene(cfg.scene), cfg.ladar_config(), cfg.seed, visibility=True)
    return scans, visible, time.perf_counter() - t0


def simulate_task(config: dict):
    """Task: :func:`simulate_group`, or ``{"error": line}``: never raises, so that the
    trials of a group that cannot be simulated become error rows (and a worker logs
    no traceback)."""
    try:
        return simulate_group(config)
    except Exception as exc:  # noqa: BLE001 - recorded by each trial of the group
        return {"error": _one_line(exc)}


def evaluate_trial(config: dict, log: bool = False, shared=None) -> dict:
    """A trial's ``metrics.json`` dict: the repeatability run of its config on the
    group's scans (``shared`` from :func:`simulate_group`, simulated here if None),
    or the log run."""
    if log:
        from gradedge.experiments.pipeline.log_run import run_log_repeatability
        from gradedge.experiments.sources.log_config import LogRunConfig

        run = LogRunConfig.from_dict(config)
        return run_log_repeatability(run.log, run).metrics()
    from gradedge.experiments.pipeline.scene_run import run_repeatability

    cfg = ExperimentConfig.from_dict(config)
    scans, visible = (shared[0], shared[1]) if shared is not None else (None, None)
    return run_repeatability(cfg, scene=_scene(cfg.scene), scans=scans, visible=visible).metrics()


def trial_task(config: dict, log: bool, objective: str, shared=None) -> dict:
    """Task: a trial's outcome, ``{"values", "objective", "seconds"}`` or ``{"error", "seconds"}``;
    never raises (a trial's error is a row of the results, not the end of the sweep)."""
    t0 = time.perf_counter()
    if isinstance(shared, dict):  # the group's simulation failed
        return {"error": shared["error"], "seconds": 0.0}
    try:
        metrics = evaluate_trial(config, log, shared)
    except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
        return {"error": _one_line(exc), "seconds": time.perf_counter() - t0}
    values = {}
    for key in HEADLINE_METRICS:
        v = _lookup(metrics, key)
        values[key] = None if v is _MISSING else v
    obj = _objective_value(metrics, objective)
    missing = obj is _MISSING
    return {"values": values, "objective": None if missing else obj, "objective_missing": missing,
            "seconds": time.perf_counter() - t0, "simulate_seconds": shared[2] if shared is not None else None}


# --------------------------------------------------------------------------- runners
class _LocalRunner:
    """The tasks in this process, one after the other; each group simulated once."""

    def __init__(self, objective):
        self.objective = objective
        self._shared: dict = {}
        self.simulate_s = 0.0

    def run(self, trials):
        for t in trials:
            shared = None
            if t.group is not None:
                if t.group not in self._shared:
                    self._shared[t.group] = simulate_task(t.config)
                    if not isinstance(self._shared[t.group], dict):
                        self.simulate_s += self._shared[t.group][2]
                shared = self._shared[t.group]
            yield t, trial_task(t.config, t.log, self.objective, shared)


class _DaskRunner:
    """One simulate task per group, one trial task per trial taking its group's
    scans as a future; results as they complete."""

    def __init__(self, client, objective):
        self.client = client
        self.objective = objective
        self._sim: dict = {}
        self._sim_seconds: dict = {}

    @property
    def simulate_s(self):
        return sum(self._sim_seconds.values())

    def run(self, trials):
        from distributed import as_completed

        futures = {}
        for t in trials:
            dep = None
            if t.group is not None:
                dep = self._sim.get(t.group)
                if dep is None:
                    dep = self._sim[t.group] = self.client.submit(simulate_task, t.config, pure=False)
            futures[self.client.submit(trial_task, t.config, t.log, self.objective, dep, pure=False)] = t
        for fut in as_completed(list(futures)):
            t = futures.pop(fut)
            if fut.status == "error":
                outcome = {"error": _one_line(fut.exception()), "seconds": 0.0}
            else:
                outcome = fut.result()
                if outcome.get("simulate_seconds") is not None:
                    self._sim_seconds[t.group] = outcome["simulate_seconds"]
            fut.release()
            yield t, outcome

    def close(self):
        for f in self._sim.values():
            f.release()
        self._sim.clear()


@contextmanager
def open_client(workers: int = 2, scheduler: str | None = None):
    """A Dask client: to ``scheduler`` (``tcp://host:port``) when given, else to a
    :class:`~distributed.LocalCluster` of ``workers`` processes of one thread each on
    localhost; yields None for ``workers == 0`` (run in this process)."""
    if scheduler is None and workers == 0:
        yield None
        return
    try:
        import distributed
    except ImportError:
        raise ImportError(f"gradedge sweep on Dask needs dask[distributed]: {EXTRA} (or --workers 0)") from None
    if scheduler is not None:
        with distributed.Client(scheduler, timeout="20s") as client:
            yield client
        return
    if workers < 0:
        raise ValueError(f"--workers must be >= 0, got {workers}")
    import logging

    with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  scheduler_port=0, dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        with distributed.Client(cluster) as client:
            yield client


# --------------------------------------------------------------------------- results files
def _columns(spec: SweepSpec) -> list:
    return ["trial_id", *spec.keys, "seed", *HEADLINE_METRICS, "objective", "status", "error", "seconds"]


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def _number(text):
    if text in (None, ""):
        return None
    try:
        v = float(text)
    except ValueError:
        return None
    return int(v) if v.is_integer() and "." not in text and "e" not in text.lower() else v


def _read_trials(path: Path, columns: list) -> dict:
    """trial_id -> row (last row of an id wins); :class:`SweepError` for another sweep's file."""
    if not path.exists() or path.stat().st_size == 0:
        return {}
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != columns:
            raise SweepError(f"{path} holds the trials of another sweep (columns {', '.join(reader.fieldnames or [])}"
                             f"; this spec writes {', '.join(columns)}); use another --out")
        rows = {}
        for row in reader:
            if row.get("status") in ("ok", "error") and row.get("trial_id"):
                rows[row["trial_id"]] = row
    return rows


class _TrialsFile:
    """trials.csv, one row appended and flushed per finished trial."""

    def __init__(self, path: Path, columns: list):
        self.path, self.columns = path, columns
        new = not path.exists() or path.stat().st_size == 0
        if not new:
            with path.open("rb") as f:  # a row cut by a crash: start the next one on a new line
                f.seek(-1, 2)
                partial = f.read(1) not in (b"\n", b"\r")
        self._f = path.open("a", newline="", encoding="utf-8")
        if not new and partial:
            self._f.write("\n")
        self._w = csv.DictWriter(self._f, fieldnames=columns)
        if new:
            self._w.writeheader()
            self._f.flush()

    def append(self, trial: Trial, outcome: dict) -> dict:
        ok = "error" not in outcome
        row = {"trial_id": trial.trial_id, **{k: _cell(v) for k, v in trial.point}, "seed": str(trial.seed)}
        values = outcome.get("values", {})
        row.update({k: _cell(values.get(k)) for k in HEADLINE_METRICS})
        obj = outcome.get("objective")
        row["objective"] = _cell(obj if isinstance(obj, (int, float)) and not isinstance(obj, bool) else None)
        row.update(status="ok" if ok else "error", error=outcome.get("error", ""),
                   seconds=f"{outcome.get('seconds', 0.0):.3f}")
        self._w.writerow(row)
        self._f.flush()
        return row

    def close(self):
        self._f.close()


def _summarise(spec: SweepSpec, trials: list, rows: dict) -> list:
    """Per point (in spec order): mean, std (ddof 1) and count over the seeds' ok trials."""
    import numpy as np

    points: dict = {}
    for t in trials:
        points.setdefault(t.point, []).append(t)
    out = []
    for point, ts in points.items():
        rs = [rows[t.trial_id] for t in ts if t.trial_id in rows]
        ok = [r for r in rs if r["status"] == "ok"]
        entry = {"point": point, "trials": [t.trial_id for t in ts], "n_seeds": len(ts), "n_ok": len(ok),
                 "n_error": len(rs) - len(ok), "metrics": {}}
        for key in (*HEADLINE_METRICS, "objective"):
            vals = np.array([v for v in (_number(r[key]) for r in ok) if v is not None], dtype=float)
            entry["metrics"][key] = {"mean": float(vals.mean()) if vals.size else None,
                                     "std": float(vals.std(ddof=1)) if vals.size > 1 else None,
                                     "count": int(vals.size)}
        out.append(entry)
    return out


def _write_summary(path: Path, spec: SweepSpec, summary: list) -> None:
    stats = ("mean", "std", "count")
    cols = [*spec.keys, "n_seeds", "n_ok", "n_error",
            *(f"{k}_{s}" for k in (*HEADLINE_METRICS, "objective") for s in stats)]
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for e in summary:
            w.writerow([*(_cell(v) for _, v in e["point"]), e["n_seeds"], e["n_ok"], e["n_error"],
                        *(_cell(e["metrics"][k][s]) for k in (*HEADLINE_METRICS, "objective") for s in stats)])


def _best(spec: SweepSpec, summary: list):
    scored = [e for e in summary if e["metrics"]["objective"]["mean"] is not None]
    if not scored:
        return None
    sign = 1.0 if spec.direction == "maximize" else -1.0
    # the first point of the spec wins a tie
    return max(scored, key=lambda e: (sign * e["metrics"]["objective"]["mean"], -summary.index(e)))


def _plot(out_dir: Path, spec: SweepSpec, summary: list) -> list:
    """``<metric>.png``: each headline metric against each swept key, mean ± std over seeds."""
    import numpy as np

    from gradedge.experiments.viz.plots import new_figure

    paths = []
    n = len(spec.params)
    for metric in HEADLINE_METRICS:
        fig, axes = new_figure(1, n, figsize=(4.0 * n, 3.2), squeeze=False)
        for ax, param in zip(axes[0], spec.params):
            xs = [dict(e["point"])[param.key] for e in summary]
            ys = [e["metrics"][metric]["mean"] for e in summary]
            es = [e["metrics"][metric]["std"] or 0.0 for e in summary]
            numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
            if numeric:
                xv = np.array(xs, dtype=float)
            else:
                labels = list(dict.fromkeys(_cell(x) for x in xs))
                xv = np.array([labels.index(_cell(x)) for x in xs], dtype=float)
                ax.set_xticks(range(len(labels)), labels)
                ax.set_xlim(-0.5, len(labels) - 0.5)
            keep = np.array([y is not None for y in ys])
            if keep.any():
                y = np.array([v for v in ys if v is not None], dtype=float)
                ax.errorbar(xv[keep], y, yerr=np.array(es, dtype=float)[keep], fmt="o", capsize=3, ms=4)
            if numeric and param.log:
                ax.set_xscale("log")
            ax.set_xlabel(param.key)
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
        fig.suptitle(f"{metric}: mean ± std over {len(spec.seeds)} seed(s)", fontsize=10)
        fig.tight_layout()
        path = out_dir / f"{metric}.png"
        fig.savefig(path, dpi=90)
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- the sweep
@dataclass(eq=False)
class SweepResult:
    """What :func:`run_sweep` did and wrote."""

    spec: SweepSpec
    out_dir: Path
    trials: list                    # the spec's trials (optuna: as asked)
    rows: dict                      # trial_id -> trials.csv row (str values) of the spec's trials
    summary: list                   # per point: {"point", "trials", "n_seeds", "n_ok", "n_error", "metrics"}
    best: dict | None               # the summary entry of the best point
    n_done: int                     # trials found done in trials.csv before the run
    n_run: int                      # trials run now
    n_errors: int                   # trials of the spec recorded as errors
    timings: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)


def run_sweep(spec: SweepSpec, out_dir, client=None, progress=None, on_start=None,
              retry_errors: bool = False) -> SweepResult:
    """Run the trials of ``spec`` not yet in ``out_dir/trials.csv`` and write the results.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : path
        The sweep's folder (created); rerunning into it resumes.
    client : distributed.Client, optional
        Run the tasks on its cluster; None runs them in this process.
    progress : callable, optional
        Called with 1 for each trial finished.
    on_start : callable, optional
        Called once before any work as ``on_start(n_done, n_to_run)`` (for optuna the
        rows already in trials.csv, capped at the sweep's size: they are matched while
        the study is replayed).
    retry_errors : bool
        Also rerun the trials recorded as errors.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"cannot create {out}: {exc.strerror or exc}") from None
    columns = _columns(spec)
    trials_path = out / "trials.csv"
    existing = _read_trials(trials_path, columns)
    done = {k for k, r in existing.items() if r["status"] == "ok" or not retry_errors}
    runner = _DaskRunner(client, spec.objective) if client is not None else _LocalRunner(spec.objective)
    rows = dict(existing)
    n_run = 0
    file = _TrialsFile(trials_path, columns)

    def execute(todo):
        nonlocal n_run
        for trial, outcome in runner.run(todo):
            if outcome.get("objective_missing"):
                raise SweepError(f"objective {spec.objective!r} is not a metric of metrics.json", file=spec.source)
            rows[trial.trial_id] = file.append(trial, outcome)
            done.add(trial.trial_id)
            n_run += 1
            if progress is not None:
                progress(1)

    try:
        if spec.mode == "optuna":
            n_done = min(len(done), spec.n_trials)
            if on_start is not None:
                on_start(n_done, spec.n_trials - n_done)
            trials, n_done = _run_optuna(spec, execute, rows, done)
        else:
            trials = expand_trials(spec)
            todo = [t for t in trials if t.trial_id not in done]
            n_done = len(trials) - len(todo)
            if on_start is not None:
                on_start(n_done, len(todo))
            execute(todo)
    finally:
        file.close()
        if hasattr(runner, "close"):
            runner.close()

    t_run = time.perf_counter() - t_start
    spec_rows = {t.trial_id: rows[t.trial_id] for t in trials if t.trial_id in rows}
    summary = _summarise(spec, trials, spec_rows)
    best = _best(spec, summary)
    files = {"trials": trials_path, "summary": out / "summary.csv", "spec": out / "spec.toml"}
    _write_summary(files["summary"], spec, summary)
    files["spec"].write_text(spec.text if spec.text is not None else dump_toml({"sweep": {"mode": spec.mode}}),
                             encoding="utf-8")
    if best is not None:
        first = next(t for t in trials if t.point == best["point"])
        files["best"] = out / "best.toml"
        files["best"].write_text(dump_toml(first.config), encoding="utf-8")
    elif (out / "best.toml").exists():
        (out / "best.toml").unlink()
    files["plots"] = _plot(out, spec, summary)
    n_errors = sum(r["status"] == "error" for r in spec_rows.values())
    timings = {"run_s": t_run, "trials_s": sum(float(r["seconds"]) for r in spec_rows.values()),
               "simulate_s": runner.simulate_s, "total_s": time.perf_counter() - t_start}
    from gradedge.experiments.results import write_run_json

    write_run_json(out, timings, sweep={
        "mode": spec.mode, "keys": list(spec.keys), "seeds": list(spec.seeds), "trials": len(trials),
        "done_before": n_done, "ran": n_run, "errors": n_errors, "objective": spec.objective,
        "direction": spec.direction, "sampler_seed": spec.sampler_seed if spec.mode != "grid" else None,
        "batch": spec.batch if spec.mode == "optuna" else None, "executor": _describe(client),
        "best": None if best is None else {"point": dict(best["point"]), **best["metrics"]["objective"]}})
    return SweepResult(spec, out, trials, spec_rows, summary, best, n_done, n_run, n_errors, timings, files)


def _describe(client) -> str:
    if client is None:
        return "in-process"
    try:
        n = len(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001
        n = "?"
    return f"dask {client.scheduler.address} ({n} workers)"


def _run_optuna(spec: SweepSpec, execute, rows: dict, done: set):
    """Ask ``batch`` points, run their trials (those not done), tell in the order asked."""
    try:
        import optuna
    except ImportError:
        raise ImportError(f"gradedge sweep with [sweep.optuna] needs optuna: {EXTRA}") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    dists = {}
    for p in spec.params:
        if p.choices is not None:
            dists[p.key] = optuna.distributions.CategoricalDistribution(p.choices)
        elif p.integer:
            dists[p.key] = optuna.distributions.IntDistribution(p.low, p.high, log=p.log)
        else:
            dists[p.key] = optuna.distributions.FloatDistribution(p.low, p.high, log=p.log)
    study = optuna.create_study(direction=spec.direction, sampler=optuna.samplers.TPESampler(seed=spec.sampler_seed))
    all_trials, listed, n_done, asked_total = [], set(), 0, 0
    done_before = set(done)
    while asked_total < spec.n:
        k = min(spec.batch, spec.n - asked_total)
        asked = [study.ask(dists) for _ in range(k)]
        asked_total += k
        batch = []
        for ot in asked:
            point = tuple((p.key, _python(ot.params[p.key])) for p in spec.params)
            batch.append([resolve_trial(spec, point, s) for s in spec.seeds])
        todo = []
        for ts in batch:
            for t in ts:
                if t.trial_id in listed:  # a point asked again: its trials ran already
                    continue
                listed.add(t.trial_id)
                all_trials.append(t)
                if t.trial_id in done_before:
                    n_done += 1
                elif t.trial_id not in done:
                    todo.append(t)
        execute(todo)
        for ot, ts in zip(asked, batch):
            vals = [_number(rows[t.trial_id]["objective"]) for t in ts
                    if t.trial_id in rows and rows[t.trial_id]["status"] == "ok"]
            if len(vals) == len(ts) and all(v is not None for v in vals):
                study.tell(ot, float(sum(vals)) / len(vals))
            else:
                study.tell(ot, state=optuna.trial.TrialState.FAIL)
    return all_trials, n_done


def _python(value):
    """numpy scalars (optuna hands some back) as Python values."""
    return value.item() if hasattr(value, "item") and not isinstance(value, (str, bytes)) else value


# --------------------------------------------------------------------------- CLI
def _format_point(point) -> str:
    return ", ".join(f"{k}={_cell(v)}" for k, v in point)


def cmd_sweep(args) -> int:
    """``gradedge sweep SPEC``: run the sweep, print where its results are and the best point."""
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("results") / f"sweep_{Path(args.spec).stem}"
    bar = None

    def on_start(n_done, n_to_run):
        nonlocal bar
        print(f"{n_done} done, {n_to_run} to run -> {out}", flush=True)
        if not args.quiet and n_to_run:
            from tqdm import tqdm

            bar = tqdm(total=n_to_run, desc="sweep", unit="trial", file=sys.stderr, leave=False)

    def step(n):
        if bar is not None:
            bar.update(n)

    try:
        with open_client(args.workers, args.scheduler) as client:
            result = run_sweep(spec, out, client=client, progress=step, on_start=on_start,
                               retry_errors=args.retry_errors)
    finally:
        if bar is not None:
            bar.close()
    print(f"{len(result.trials)} trials ({result.n_run} run now, {result.n_errors} errors) in "
          f"{result.timings['run_s']:.1f} s: {out / 'trials.csv'}, {out / 'summary.csv'}")
    if result.best is None:
        print(f"no point has a value of {spec.objective}: no best.toml")
    else:
        m = result.best["metrics"]["objective"]
        std = f" ± {m['std']:.3g}" if m["std"] is not None else ""
        print(f"best by {spec.objective} ({spec.direction}): {_format_point(result.best['point'])}: "
              f"{m['mean']:.4g}{std} over {m['count']} seed(s) -> {result.files['best']}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge sweep SPEC [--out DIR] [--workers N | --scheduler ADDRESS] [--quiet]``."""
    p = subparsers.add_parser("sweep", help="grid, random or Optuna search over config keys, on Dask "
                                            "(see docs/sweep.md)")
    p.add_argument("spec", help="sweep spec TOML ([sweep] with [sweep.grid], [sweep.random] or [sweep.optuna])")
    p.add_argument("--out", help="the sweep's folder; rerunning into it runs only the missing trials "
                                 "(default results/sweep_<spec name>)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=2,
                   help="local Dask worker processes (default 2); 0 runs in this process without Dask")
    g.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, tcp://host:port")
    p.add_argument("--retry-errors", action="store_true", help="also rerun the trials recorded as errors")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
    return p
