"""The sweep spec: the ``[sweep]`` table of a TOML file, checked (:func:`load_spec`).

The format is described in :mod:`gradedge.experiments.tools.sweep`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from gradedge.experiments.config import ConfigError, apply_sets, dump_toml, read_toml, toml_value

__all__ = ["SweepError", "Param", "SweepSpec", "HEADLINE_METRICS", "MODES", "DEFAULT_OBJECTIVE", "EXTRA", "MAX_TRIALS",
           "load_spec",
           "spec_from_dict", "resolve_config", "set_text"]


#: The metrics of trials.csv and summary.csv (dotted keys of metrics.json).
HEADLINE_METRICS = ("repeatability.headline.kappa", "repeatability.headline.rate", "repeatability.headline.chance",
                    "truth.own.precision", "truth.own.recall", "gain_all", "ratio_gain_all", "repeated_all",
                    "null_repeated_all", "truth.precision", "truth.recall")


MODES = ("grid", "random", "optuna")


DEFAULT_OBJECTIVE = "repeatability.headline.kappa"


EXTRA = "pip install 'gradedge[sweep]'"


#: The most trials (points × seeds) one sweep may have.  Every trial of a grid or
#: random sweep is resolved and checked before the first runs (0.15 ms and a few KB
#: each), and a trial costs 0.1-1 s of a worker: 10,000 are hours of work and a
#: bigger spec is more likely a typo (``n = 100000000``) than a plan.
MAX_TRIALS = 10_000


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
    log: bool = False               # a log sweep rather than a simulated one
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


_SWEEP_KEYS = {"scene", "sensor", "log", "config", "seeds", "set", "best", "direction", *MODES}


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
        if len({toml_value(v) for v in value}) != len(value):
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
    """The base config tables (:class:`gradedge.experiments.run_config.RunConfig`'s) and
    whether it is a log run."""
    from gradedge.experiments.run_config import load_run_config

    config, scene, log, sensor = sweep.get("config"), sweep.get("scene"), sweep.get("log"), sweep.get("sensor")
    for key, value in (("config", config), ("scene", scene), ("log", log), ("sensor", sensor)):
        if value is not None and (not isinstance(value, str) or not value):
            raise SweepError(f"expected a name or path, got {value!r}", file=source, table="sweep", key=key)
    if scene is not None and log is not None:
        raise SweepError("scene and log exclude each other: a log brings its own scans", file=source, table="sweep")
    run = load_run_config(config, sets, scene=scene, log=log, sensor=sensor)
    if run.kind == "log" and run.log is None:
        raise SweepError("a log sweep needs [sweep] log or a [log] path in its config", file=source, table="sweep")
    return run.to_dict(), run.kind == "log"


def resolve_config(base: dict, log: bool, sets) -> dict:
    """The resolved config tables of ``base`` with ``sets`` applied (validated)."""
    from gradedge.experiments.run_config import RunConfig, refuse_unused_sets

    refuse_unused_sets("log" if log else "scene", sets)
    return RunConfig.from_dict(apply_sets(base, sets), source="--set").check().to_dict()


def _check_update_rule(params, base: dict, log: bool, source, where) -> None:
    """A sweep of ``detector.update`` beside ``detector.name`` is refused at once where a
    name has no update rule: each value checked alone passes, the pair fails at its trial
    (and in a grid it would be a trial that repeats another)."""
    by_key = {p.key: p for p in params}
    if "detector.update" not in by_key:
        return
    names = by_key["detector.name"].choices if "detector.name" in by_key else [base["detector"].get("name")]
    for name in names or ():
        for update in by_key["detector.update"].choices or ():
            try:
                resolve_config(base, log, [set_text("detector.name", name), set_text("detector.update", update)])
            except ConfigError as exc:
                raise SweepError(f"detector.name = {toml_value(name)} with detector.update = {toml_value(update)}: "
                                 f"{exc}; sweep the update rule over the gradient family alone", file=source,
                                 table=where) from None


def set_text(key, value) -> str:
    return f"{key}={toml_value(value)}"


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
    seen = set()
    for key, _ in items:  # "detector.gate" = [...] beside [sweep.grid.detector] gate = [...]: one would be lost
        if key in seen:
            raise SweepError("swept twice (a quoted dotted key and a nested table name the same key): give it once",
                             file=source, table=where, key=key)
        seen.add(key)
    if mode == "grid":  # before each value is checked: a huge grid is refused at once
        raw_seeds = sweep.get("seeds")
        n_seeds = len(raw_seeds) if isinstance(raw_seeds, list) and raw_seeds else 1
        _check_size(math.prod(len(v) if isinstance(v, list) else 1 for _, v in items) * n_seeds, mode, n_seeds,
                    source, where)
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
                resolve_config(base, log, [set_text(key, sample)])
            except ConfigError as exc:
                raise SweepError(f"{key} = {toml_value(sample)}: {exc}", file=source, table=where) from None
        params.append(param)
    _check_update_rule(params, base, log, source, where)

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
        if "direction" in sweep and "direction" in options and options["direction"] != sweep["direction"]:
            raise _err(source, "sweep", "direction and [sweep.optuna] direction differ: set one")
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
    spec = SweepSpec(mode=mode, params=tuple(params), seeds=tuple(seeds), base=base, log=log, sets=sets,
                     objective=objective, direction=direction, source=source, text=text, **kwargs)
    _check_size(spec.n_trials, mode, len(seeds), source, where)
    return spec


def _check_size(n_trials: int, mode: str, n_seeds: int, source, where) -> None:
    """:class:`SweepError` for a sweep of more than :data:`MAX_TRIALS` trials."""
    if n_trials > MAX_TRIALS:
        key = {"grid": None, "random": "n", "optuna": "n_trials"}[mode]
        raise SweepError(f"{n_trials:,} trials ({key or 'grid points'} × {n_seeds} seed(s)); a sweep has at most "
                         f"{MAX_TRIALS:,}: narrow it or split it into several sweeps", file=source, table=where,
                         key=key)


def grid_spec(grid: list[str], scene: str | None = None, sensor: str | None = None, log: str | None = None,
              seeds: str | None = None, sets=()) -> SweepSpec:
    """A grid sweep from the command line: ``grid`` strings ``KEY=V1,V2,...`` (each value
    read as TOML, as ``--set`` reads it), with the spec's ``scene``/``sensor``/``log``,
    ``seeds`` (``"0,1,2"``) and ``set`` strings; validated as a spec file is."""
    from gradedge.experiments.config import parse_set

    table: dict = {}
    for text in grid:
        key, _, values = text.partition("=")
        if not key or not values:
            raise SweepError(f"--grid {text[:80]!r}: expected KEY=V1,V2,... (e.g. detector.gate=9,16,25)")
        if key.strip() in table:  # a second --grid of a key would replace the first's values, silently
            raise SweepError(f"--grid {key.strip()} is given twice: give its values once, "
                             f"--grid {key.strip()}=V1,V2,...")
        if not all(v.strip() for v in values.split(",")):  # "9,,16": no value between two commas
            raise SweepError(f"--grid {text[:80]!r}: an empty value; expected KEY=V1,V2,... "
                             f"(e.g. detector.gate=9,16,25)")
        table[key.strip()] = [parse_set(f"x={v.strip()}")[1] for v in values.split(",")]
    sweep: dict = {k: v for k, v in (("scene", scene), ("sensor", sensor), ("log", log)) if v is not None}
    if seeds is not None:
        try:
            sweep["seeds"] = [int(s) for s in seeds.split(",")]  # an empty item ("0,,1") is no seed: refused
        except ValueError:
            raise SweepError(f"--seeds {seeds[:80]!r}: expected whole numbers, e.g. 0,1,2") from None
    if sets:
        sweep["set"] = list(sets)
    # the grid's keys hold dots: quoted, so that the copy reads back as this spec
    text = "# from the command line\n" + dump_toml({"sweep": sweep}) + "\n[sweep.grid]\n" + "".join(
        f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in table.items())
    sweep["grid"] = table
    return spec_from_dict({"sweep": sweep}, source="--grid", text=text)


def load_spec(path) -> SweepSpec:
    """Read and validate a sweep spec file (module docstring)."""
    path = Path(path)
    data = read_toml(path)
    return spec_from_dict(data, source=str(path), text=path.read_text(encoding="utf-8"))
