"""The detector and the repeatability experiment on real scans (issue 5).

Two entry points, both streaming a log or bag scan by scan through
:func:`gradedge.io.open_scans` (never loading it whole):

* :func:`detect_log` — the on-line detector over every scan; the events table
  (scan, sample, kind, bearing, range, D, world x y where the scan has a pose).
* :func:`run_log_repeatability` — Section 5's experiment on a real trajectory:
  windows of ``window`` (default 5) scans chosen along the path, in each the same
  feature placement (:func:`experiments.repeatability.features_from_events`), the same
  association (:func:`experiments.association.associate`) at the same radii and the
  same chance baseline (:func:`experiments.chance.chance_baseline`) as the simulated
  run, then the counts aggregated over all windows (mean, std, min, max).

How windows are chosen
----------------------
Greedy along the path, then cut into consecutive blocks (:func:`choose_windows`):

1. *Travel* is the path length of the robot poses (``Scan.pose`` x, y: VERTEX2 when
   the log has them), summed over consecutive scans of the log — all of them, not
   only the chosen ones.
2. The *chain*: the first scan with a pose is chosen; after it, each scan whose travel
   since the last chosen scan is at least ``spacing`` (default 1 m; 1e-9 m
   tolerance for rounding) is chosen too.  Consecutive chain scans are therefore at
   least ``spacing`` of travel apart (and usually less than ``spacing`` plus one
   scan-to-scan step: fr079's median step is 0.31 m).
3. Window ``w`` is the chain scans ``w·stride … w·stride + window − 1``.  The default
   ``stride = window`` gives non-overlapping windows, each starting ``spacing`` of
   travel after the previous one ended; ``stride < window`` gives overlapping ones
   (``stride = 1``: a sliding window).  A trailing part shorter than ``window`` is
   dropped.  ``max_windows`` stops reading once that many windows are full.

Travel, not straight-line distance: a robot that turns on the spot travels nothing
and contributes no new window scan; one that drives back and forth does.

Randomness and determinism
--------------------------
The chance baseline of variant ``k`` (0 = the configured placement, 1 = the other
side, 2 = gradient events only) in window ``w`` draws from
``numpy.random.default_rng([seed, 1000 + k, w])``.  ``metrics.json`` holds no
timings, so the same log, options and seed give the same bytes.

Aggregation
-----------
Per window and radius the counts of the simulated run (``repeated_all``,
``repeated_at_least_two``, ``chance_repeated_all``, ``chance_repeated_at_least_two``,
the ratios).  In ``metrics.json`` every count is the **mean over windows**; the
ratios ``ratio_all``/``ratio_at_least_two`` are ratios of those means (defined
whenever the mean chance level is > 0); ``chance_*_std`` is the pooled within-window
standard deviation over the draws, √(mean of the per-window variances).  The spread
over windows sits under ``spread``: for each count and for the per-window ratio,
``mean``, ``std`` (ddof = 1; ``null`` with fewer than 2 windows), ``min``, ``max``
and ``n`` (windows in which it is defined: a window whose chance level is 0 has no
ratio).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import gradedge as ge
import gradedge.io as gio
from experiments.association import associate
from experiments.chance import chance_baseline, ratio_to_chance
from experiments.config import ConfigError, DetectorConfig, ExperimentConfig, _number, dump_toml, read_toml
from experiments.repeatability import CHANCE_STREAM, COUNT_KEYS, Features, Variant, features_from_events

__all__ = [
    "ReadOptions", "WindowConfig", "LogRunConfig", "load_log_config", "choose_windows",
    "LogDetection", "detect_log", "write_log_detection",
    "LogScan", "WindowRun", "LogRepeatabilityResult", "run_log_repeatability", "write_log_repeatability",
    "COUNT_KEYS", "summary",
]

#: Travel shortfall tolerated when comparing with ``spacing`` (m): sums of steps round.
TRAVEL_TOLERANCE = 1e-9


# --------------------------------------------------------------------------- options
def _variance_text(model: gio.VarianceModel) -> str:
    """The ``--variance`` form of a model, which :meth:`VarianceModel.parse` reads back."""
    return repr(model.sigma0) if model.sigma_slope == 0.0 else f"{model.sigma0!r}+{model.sigma_slope!r}r"


@dataclass(frozen=True)
class ReadOptions:
    """How a log or bag is read (the options of :func:`gradedge.io.open_scans`).

    ``variance`` takes a :class:`~gradedge.io.VarianceModel` or its text form
    (``"0.01"``, ``"0.01+0.002r"``); ``None`` options are left to the reader.
    """

    variance: gio.VarianceModel = gio.DEFAULT_VARIANCE
    lenient: bool = False
    topic: str | None = None
    poses: str | None = None
    laser: str | None = None
    range_max: float | None = None

    def __post_init__(self):
        v = self.variance
        if v is None:
            v = gio.DEFAULT_VARIANCE
        elif isinstance(v, str):
            try:
                v = gio.VarianceModel.parse(v)
            except ValueError as exc:
                raise ConfigError(str(exc), table="log", key="variance") from None
        elif not isinstance(v, gio.VarianceModel):
            raise ConfigError(f"expected a variance model such as '0.01+0.002r', got {v!r}", table="log",
                              key="variance")
        object.__setattr__(self, "variance", v)
        if not isinstance(self.lenient, bool):
            raise ConfigError(f"expected true or false, got {self.lenient!r}", table="log", key="lenient")
        for key in ("topic", "poses", "laser"):
            value = getattr(self, key)
            if value is not None and not isinstance(value, str):
                raise ConfigError(f"expected a string, got {value!r}", table="log", key=key)
        if self.range_max is not None:
            object.__setattr__(self, "range_max", _number(self.range_max, "log", "range_max", lo=0.0, lo_open=True))

    def open(self, path):
        """A streaming reader for ``path`` (see :func:`gradedge.io.open_scans`)."""
        return gio.open_scans(path, variance=self.variance, lenient=self.lenient, topic=self.topic,
                              poses=self.poses, laser=self.laser, range_max=self.range_max)

    def to_dict(self) -> dict:
        """TOML-ready: the variance in its text form, unset options left out."""
        out = {"variance": _variance_text(self.variance), "lenient": self.lenient}
        out.update({k: getattr(self, k) for k in ("topic", "poses", "laser", "range_max")
                    if getattr(self, k) is not None})
        return out


@dataclass(frozen=True)
class WindowConfig:
    """How windows of scans are chosen along the trajectory (module docstring)."""

    spacing: float = 1.0
    window: int = 5
    stride: int | None = None
    max_windows: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "spacing", _number(self.spacing, "windows", "spacing", lo=0.0))
        object.__setattr__(self, "window", _number(self.window, "windows", "window", lo=2, integer=True))
        stride = self.window if self.stride is None else _number(self.stride, "windows", "stride", lo=1,
                                                                   integer=True)
        object.__setattr__(self, "stride", stride)
        if self.max_windows is not None:
            object.__setattr__(self, "max_windows", _number(self.max_windows, "windows", "max_windows", lo=1,
                                                            integer=True))

    def to_dict(self) -> dict:
        out = {"spacing": self.spacing, "window": self.window, "stride": self.stride}
        if self.max_windows is not None:
            out["max_windows"] = self.max_windows
        return out

    def describe(self) -> str:
        overlap = "non-overlapping" if self.stride >= self.window else f"overlapping (stride {self.stride})"
        return (f"windows of {self.window} scans, >= {self.spacing:g} m of travel between consecutive scans, "
                f"{overlap}" + (f", at most {self.max_windows}" if self.max_windows else ""))


@dataclass(frozen=True)
class LogRunConfig:
    """Everything that determines a real-data repeatability run; saved as ``config.toml``.

    TOML tables: ``[experiment]`` (seed, radius, radii, chance_draws), ``[detector]``,
    ``[features]`` (as :mod:`experiments.config`), ``[log]`` (path and
    :class:`ReadOptions`), ``[windows]`` (:class:`WindowConfig`).
    """

    log: str | None = None
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    read: ReadOptions = field(default_factory=ReadOptions)
    windows: WindowConfig = field(default_factory=WindowConfig)

    def to_dict(self) -> dict:
        e = self.experiment
        log = ({"path": self.log} if self.log is not None else {}) | self.read.to_dict()
        return {
            "experiment": {"seed": e.seed, "radius": e.radius, "radii": list(e.radii), "chance_draws": e.chance_draws},
            "detector": {k: v for k, v in dataclasses.asdict(e.detector).items() if v is not None},
            "features": dataclasses.asdict(e.features),
            "log": log,
            "windows": self.windows.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict, source: str | None = None) -> "LogRunConfig":
        data = dict(data)
        log = data.pop("log", {})
        windows = data.pop("windows", {})
        try:
            for table, body, known in (("log", log, {f.name for f in dataclasses.fields(ReadOptions)} | {"path"}),
                                       ("windows", windows, {f.name for f in dataclasses.fields(WindowConfig)})):
                if not isinstance(body, dict):
                    raise ConfigError("expected a table", table=table)
                for key in body:
                    if key not in known:
                        raise ConfigError(f"unknown key; expected one of {', '.join(sorted(known))}", table=table,
                                          key=key)
            log = dict(log)
            path = log.pop("path", None)
            if path is not None and not isinstance(path, str):
                raise ConfigError(f"expected a path, got {path!r}", table="log", key="path")
            return cls(log=path, experiment=ExperimentConfig.from_dict(data, source=source),
                       read=ReadOptions(**log), windows=WindowConfig(**windows))
        except ConfigError as exc:
            if source is not None and exc.file is None:
                raise ConfigError(str(exc), file=source) from None
            raise

    def replace(self, *, log=None, experiment=None, read=None, windows=None) -> "LogRunConfig":
        """A copy; ``experiment`` takes :meth:`ExperimentConfig.replace` keywords, ``read``
        and ``windows`` dicts of fields (``None`` values ignored everywhere)."""
        def clean(d):
            return {k: v for k, v in (d or {}).items() if v is not None}

        exp = self.experiment.replace(**clean(experiment)) if clean(experiment) else self.experiment
        rd = dataclasses.replace(self.read, **clean(read)) if clean(read) else self.read
        win = self.windows
        if clean(windows):
            changes = clean(windows)
            if "window" in changes and "stride" not in changes and self.windows.stride == self.windows.window:
                changes["stride"] = None  # keep "non-overlapping" when only the size changes
            win = WindowConfig(**{**dataclasses.asdict(self.windows), **changes})
        return LogRunConfig(log=self.log if log is None else str(log), experiment=exp, read=rd, windows=win)


def load_log_config(path=None) -> LogRunConfig:
    """Read a :class:`LogRunConfig` from TOML (a simulated run's config is accepted too:
    its scene and ladar tables are validated and unused); defaults when ``path`` is None."""
    if path is None:
        return LogRunConfig()
    return LogRunConfig.from_dict(read_toml(path), source=str(path))


# --------------------------------------------------------------------------- windows
class _Chain:
    """Streaming form of steps 1–2 of the window rule: offer scans in log order."""

    def __init__(self, spacing: float):
        self.spacing = spacing
        self.travel = 0.0  # path length from the first posed scan (m)
        self._last_xy = None
        self._chosen_at = None  # travel of the last chosen scan

    def offer(self, xy) -> bool:
        """Add the next scan's robot position (m); True when it joins the chain."""
        x, y = float(xy[0]), float(xy[1])
        if self._last_xy is not None:
            self.travel += math.hypot(x - self._last_xy[0], y - self._last_xy[1])
        self._last_xy = (x, y)
        if self._chosen_at is None or self.travel - self._chosen_at >= self.spacing - TRAVEL_TOLERANCE:
            self._chosen_at = self.travel
            return True
        return False


def choose_windows(positions, spacing: float = 1.0, window: int = 5, stride: int | None = None,
                   max_windows: int | None = None) -> list[tuple[int, ...]]:
    """Windows of scans along a trajectory (the rule of the module docstring).

    Parameters
    ----------
    positions : (n, 2) float
        Robot positions (m) of the log's scans in order.
    spacing : float
        Least travel between consecutive scans of a window (m), >= 0.
    window : int
        Scans per window, >= 2.
    stride : int, optional
        Chain scans between the starts of consecutive windows; default ``window``
        (non-overlapping).
    max_windows : int, optional

    Returns
    -------
    list of tuple of int
        Each window as indices into ``positions``, increasing.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must have shape (n, 2), got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions must be finite (m)")
    cfg = WindowConfig(spacing, window, stride, max_windows)
    chain_rule = _Chain(cfg.spacing)
    chain = [i for i, p in enumerate(pos) if chain_rule.offer(p)]
    out = []
    start = 0
    while start + cfg.window <= len(chain) and (cfg.max_windows is None or len(out) < cfg.max_windows):
        out.append(tuple(chain[start:start + cfg.window]))
        start += cfg.stride
    return out


def _scan_index(scan: ge.Scan, fallback: int) -> int:
    return int(scan.meta.get("index", fallback))


# --------------------------------------------------------------------------- detect_log
EVENT_COLUMNS = ("scan", "index", "kind", "bearing_rad", "range_m", "D", "last_index", "next_index", "near_index",
                 "x_m", "y_m")


@dataclass(eq=False)
class LogDetection:
    """The on-line detector over every scan of a log.

    Attributes
    ----------
    source : str
        The log or bag read.
    detector : DetectorConfig
    read : ReadOptions
    stats : gradedge.io.ReadStats
        What the reader did (final: the whole log was read, unless ``max_scans``).
    events : dict of str to (m,) array
        The events table, one row per event, columns :data:`EVENT_COLUMNS`: ``scan``
        (the scan's index in the log, ``meta["index"]``), ``index`` (sample where the
        event was noted), ``kind``, ``bearing_rad`` (of ``index``, robot frame),
        ``range_m`` (of ``index`` as received: ±inf/NaN for a gap), ``D`` (Eq. 11,
        NaN unless ``gradient``), ``last_index``/``next_index``/``near_index`` (the
        event's sides, -1 when unknown), ``x_m``/``y_m`` (world position of the
        near-side sample; NaN when the scan has no pose).
    scans : int
        Scans run.
    posed_scans : int
        Scans with a pose (their events have world x, y).
    events_per_scan : (scans,) int
    timings : dict
    """

    source: str
    detector: DetectorConfig
    read: ReadOptions
    stats: object
    events: dict
    scans: int
    posed_scans: int
    events_per_scan: np.ndarray
    max_scans: int | None = None
    timings: dict = field(default_factory=dict)

    def __len__(self):
        return int(self.events["scan"].size)

    def metrics(self) -> dict:
        """JSON-ready summary (no timings: the same log and options give the same bytes)."""
        kinds = self.events["kind"]
        per = self.events_per_scan
        return {
            "source": self.source,
            "detector": self.detector.name,
            "detector_config": self.detector.kwargs(),
            "variance_model": self.read.variance.to_dict(),
            "read_options": self.read.to_dict(),
            "max_scans": self.max_scans,
            "scans": self.scans,
            "posed_scans": self.posed_scans,
            "events": len(self),
            "events_by_kind": {k: int(np.count_nonzero(kinds == k)) for k in ge.EVENT_KINDS},
            "events_per_scan": _spread(per.tolist()),
            "read": self.stats.to_dict(),
        }


def detect_log(path, detector: DetectorConfig | None = None, read: ReadOptions | None = None, *,
               max_scans: int | None = None, progress=None) -> LogDetection:
    """Run the on-line detector over every scan of a CARMEN log or ROS bag.

    Parameters
    ----------
    path : path
        Log or bag (see :func:`gradedge.io.open_scans`).
    detector : DetectorConfig, optional
        Default the gradient detector with gate 9.
    read : ReadOptions, optional
        Variance model, leniency, topic, ...
    max_scans : int, optional
        Stop after this many scans (the read stats then cover what was read).
    progress : callable, optional
        Called as ``progress(scans=1)`` after each scan.

    Errors of the log (:class:`gradedge.io.LogError`, a ValueError) propagate.
    """
    detector = detector or DetectorConfig()
    read = read or ReadOptions()
    if max_scans is not None:
        max_scans = _number(max_scans, None, "max_scans", lo=1, integer=True)
    kwargs = detector.kwargs()
    cols = {k: [] for k in EVENT_COLUMNS}
    per_scan = []
    posed = 0
    t0 = time.perf_counter()
    reader = read.open(path)
    for k, scan in enumerate(reader):
        result = ge.detect_scan(scan, detector=detector.name, **kwargs)
        pts = scan.points() if scan.pose is not None else None
        posed += scan.pose is not None
        bearings = scan.bearings
        s = _scan_index(scan, k)
        for e in result.events:
            near = e.near_index()
            xy = pts[near] if (pts is not None and near is not None) else (math.nan, math.nan)
            cols["scan"].append(s)
            cols["index"].append(e.index)
            cols["kind"].append(e.kind)
            cols["bearing_rad"].append(bearings[e.index])
            cols["range_m"].append(e.range)
            cols["D"].append(math.nan if e.D is None else e.D)
            cols["last_index"].append(-1 if e.last_index is None else e.last_index)
            cols["next_index"].append(-1 if e.next_index is None else e.next_index)
            cols["near_index"].append(-1 if near is None else near)
            cols["x_m"].append(xy[0])
            cols["y_m"].append(xy[1])
        per_scan.append(len(result.events))
        if progress is not None:
            progress(scans=1)
        if max_scans is not None and len(per_scan) >= max_scans:
            break
    ints = ("scan", "index", "last_index", "next_index", "near_index")
    events = {k: np.array(v, dtype=np.int64 if k in ints else ("<U8" if k == "kind" else np.float64))
              for k, v in cols.items()}
    return LogDetection(source=str(path), detector=detector, read=read, stats=reader.stats, events=events,
                        scans=len(per_scan), posed_scans=posed, events_per_scan=np.array(per_scan, dtype=np.int64),
                        max_scans=max_scans, timings={"detect_s": time.perf_counter() - t0})


def _f(value, digits):
    """CSV text of a float: fixed digits, ``inf``/``-inf``/``nan`` spelled, NaN for D empty."""
    return f"{value:.{digits}f}" if math.isfinite(value) else repr(float(value))


def write_log_detection(det: LogDetection, run_dir) -> dict:
    """``events.csv``, ``metrics.json`` (read stats and counts) and ``run.json`` into ``run_dir``."""
    from experiments.results import write_json

    run_dir = Path(run_dir)
    ev = det.events
    with open(run_dir / "events.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(EVENT_COLUMNS)
        for j in range(len(det)):
            w.writerow([int(ev["scan"][j]), int(ev["index"][j]), ev["kind"][j], f"{ev['bearing_rad'][j]:.6f}",
                        _f(ev["range_m"][j], 4), "" if math.isnan(ev["D"][j]) else f"{ev['D'][j]:.3f}",
                        *("" if ev[k][j] < 0 else int(ev[k][j]) for k in ("last_index", "next_index", "near_index")),
                        *("" if math.isnan(ev[k][j]) else f"{ev[k][j]:.4f}" for k in ("x_m", "y_m"))])
    metrics = det.metrics()
    write_json(run_dir / "metrics.json", metrics)
    write_json(run_dir / "run.json", {"timings_s": det.timings, "gradedge_version": ge.__version__})
    return metrics


# --------------------------------------------------------------------------- repeatability
@dataclass(eq=False)
class LogScan:
    """One chain scan (a candidate window member) and what the detector gave there.

    Attributes
    ----------
    index : int
        The scan's index in the log (``meta["index"]``).
    pose : (3,) float
        Robot pose (x, y, heading) (m, m, rad).
    travel : float
        Path length from the first posed scan of the log (m).
    features : Features
        The features placed as configured (side, gaps).
    placements : dict of str to (m, 2) float
        World positions of each variant's features (``default``, the other side,
        ``gradient_only``).
    candidates : (v, 2) float
        World positions of the scan's valid samples (where chance points may fall).
    """

    index: int
    pose: tuple
    travel: float
    features: Features
    placements: dict
    candidates: np.ndarray


@dataclass(eq=False)
class WindowRun:
    """One window: its scans and, per variant, the association and chance baseline."""

    index: int
    scans: list
    variants: dict  # name -> experiments.repeatability.Variant

    @property
    def scan_indices(self) -> list[int]:
        return [s.index for s in self.scans]

    def association(self, radius):
        return self.variants["default"].associations[radius]


def _spread(values) -> dict:
    """Mean, std (ddof 1), min, max and n of the defined (non-None) values."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size >= 2 else None,
            "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}


def _aggregate(rows: list[dict], radius: float) -> dict:
    """One ``by_radius`` row of the simulated run's keys, means over windows, plus ``spread``."""
    mean = {k: float(np.mean([r[k] for r in rows])) for k in
            ("repeated_all", "repeated_at_least_two", "chance_repeated_all", "chance_repeated_at_least_two")}
    out = {"radius_m": radius, **mean}
    for k in ("chance_repeated_all_std", "chance_repeated_at_least_two_std"):
        out[k] = float(math.sqrt(np.mean([r[k] ** 2 for r in rows])))  # pooled within-window std
    out["ratio_all"] = ratio_to_chance(mean["repeated_all"], mean["chance_repeated_all"])
    out["ratio_at_least_two"] = ratio_to_chance(mean["repeated_at_least_two"], mean["chance_repeated_at_least_two"])
    out["spread"] = {k: _spread([r[k] for r in rows]) for k in COUNT_KEYS}
    return out


@dataclass(eq=False)
class LogRepeatabilityResult:
    """Everything a real-data repeatability run produced; :meth:`metrics` is saved."""

    config: LogRunConfig
    stats: object  # gradedge.io.ReadStats
    windows: list
    trajectory: np.ndarray  # (n, 3) robot poses of every posed scan read
    trajectory_index: np.ndarray  # (n,) their log indices
    chain: list  # log indices of the chain scans
    stopped_early: bool = False
    timings: dict = field(default_factory=dict)

    @property
    def experiment(self) -> ExperimentConfig:
        return self.config.experiment

    def variant_names(self) -> list[str]:
        return list(self.windows[0].variants) if self.windows else ["default"]

    def by_radius(self, variant: str = "default") -> list[dict]:
        return [_aggregate([w.variants[variant].counts(r) for w in self.windows], r) for r in self.experiment.radii]

    def best_window(self, radius=None) -> WindowRun:
        """The window with the most all-pose groups at ``radius`` (the first on ties)."""
        radius = self.experiment.radius if radius is None else radius
        return max(self.windows, key=lambda w: (w.association(radius).repeated_all, -w.index))

    def metrics(self) -> dict:
        """The JSON-ready summary: the simulated run's keys as means over windows, plus
        ``spread``, ``n_windows``, the windows, the read stats and the variance model."""
        cfg = self.experiment
        rows = self.by_radius()
        top = next(r for r in rows if r["radius_m"] == cfg.radius)
        n_feat = np.array([[len(s.features) for s in w.scans] for w in self.windows], dtype=np.float64)
        n_grad = np.array([[int((s.features.kind == "gradient").sum()) for s in w.scans] for w in self.windows],
                          dtype=np.float64)
        return {
            "source": self.config.log,
            "format": self.stats.format,
            "detector": cfg.detector.name,
            "detector_config": cfg.detector.kwargs(),
            "features_config": {"side": cfg.features.side, "gaps": cfg.features.gaps},
            "seed": cfg.seed,
            "windows_config": {**self.config.windows.to_dict(), "rule": self.config.windows.describe()},
            "n_windows": len(self.windows),
            "windows": [w.scan_indices for w in self.windows],
            "chain_scans": len(self.chain),
            "stopped_early": self.stopped_early,
            "radius_m": cfg.radius,
            "features_per_pose": n_feat.mean(axis=0).tolist(),
            "gradient_features_per_pose": n_grad.mean(axis=0).tolist(),
            "features_per_scan": _spread(n_feat.ravel().tolist()),
            **{k: top[k] for k in COUNT_KEYS},
            "spread": top["spread"],
            "chance_draws": cfg.chance_draws,
            "by_radius": rows,
            "variants": {
                name: {"features_per_pose": np.array([[len(s.placements[name]) for s in w.scans]
                                                      for w in self.windows], dtype=np.float64).mean(axis=0).tolist(),
                       "by_radius": self.by_radius(name)}
                for name in self.variant_names() if name != "default"},
            "variance_model": self.config.read.variance.to_dict(),
            "read": self.stats.to_dict(),
        }

    def window_rows(self) -> list[dict]:
        """Per window and radius: the counts (the rows of ``windows.csv``)."""
        out = []
        for w in self.windows:
            for r in self.experiment.radii:
                c = w.variants["default"].counts(r)
                out.append({"window": w.index, "radius_m": r, "scans": " ".join(map(str, w.scan_indices)),
                            "travel_start_m": w.scans[0].travel, "travel_end_m": w.scans[-1].travel,
                            "features": " ".join(str(len(s.features)) for s in w.scans),
                            **{k: c[k] for k in COUNT_KEYS}})
        return out


def _placements(scan, detection, features, cfg: ExperimentConfig, variants: bool) -> dict:
    out = {"default": features.xy}
    if variants:
        other = "far" if cfg.features.side == "near" else "near"
        out[f"{other}_side"] = features_from_events(scan, detection, other, cfg.features.gaps).xy
        out["gradient_only"] = features.select(features.kind == "gradient").xy
    return out


def _score_window(w: int, scans: list, cfg: ExperimentConfig) -> WindowRun:
    """The simulated run's association and chance baseline, for one window."""
    candidates = [s.candidates for s in scans]
    variants = {}
    for k, name in enumerate(scans[0].placements):
        points = [s.placements[name] for s in scans]
        assocs = {r: associate(points, r) for r in cfg.radii}
        chance = chance_baseline(candidates, [len(p) for p in points], cfg.radii,
                                 rng=np.random.default_rng([cfg.seed, CHANCE_STREAM + k, w]), draws=cfg.chance_draws)
        variants[name] = Variant(name, points, assocs, chance)
    return WindowRun(w, list(scans), variants)


def run_log_repeatability(path, config: ExperimentConfig | LogRunConfig | None = None,
                          read: ReadOptions | None = None, *, spacing: float | None = None,
                          window: int | None = None, stride: int | None = None, max_windows: int | None = None,
                          variants: bool = True, progress=None) -> LogRepeatabilityResult:
    """Section 5's repeatability experiment over windows of a real log (module docstring).

    Parameters
    ----------
    path : path
        CARMEN log or ROS bag whose scans have poses.
    config : ExperimentConfig or LogRunConfig, optional
        Seed, radii, chance draws, detector and feature placement (the scene and ladar
        of an ExperimentConfig are unused).  A LogRunConfig brings read options and
        window settings too; the keyword arguments override them.
    read : ReadOptions, optional
    spacing, window, stride, max_windows
        :class:`WindowConfig` fields (defaults 1 m, 5 scans, non-overlapping, all).
    variants : bool
        Also score the other side and gradient events only (as the simulated run
        does); False triples the speed.
    progress : callable, optional
        Called as ``progress(scans=1)`` for each scan read and ``progress(windows=1)``
        for each window scored.

    Raises
    ------
    ValueError
        A scan without a pose, a log too short for one window, or a
        :class:`~gradedge.io.LogError` of the reader.
    """
    run = config if isinstance(config, LogRunConfig) else LogRunConfig(experiment=config or ExperimentConfig())
    run = run.replace(log=str(path),
                      windows={"spacing": spacing, "window": window, "stride": stride, "max_windows": max_windows})
    if read is not None:
        run = dataclasses.replace(run, read=read)
    cfg, wcfg = run.experiment, run.windows
    det_kwargs = cfg.detector.kwargs()

    t0 = time.perf_counter()
    timings = {"detect_s": 0.0, "score_s": 0.0}
    reader = run.read.open(path)
    chain_rule = _Chain(wcfg.spacing)
    pending: list[LogScan] = []  # chain scans not yet consumed by every window they belong to
    chain_index: list[int] = []
    windows: list[WindowRun] = []
    traj, traj_index = [], []
    stopped = False
    to_skip = 0  # chain scans between windows when stride > window
    for k, scan in enumerate(reader):
        s_index = _scan_index(scan, k)
        if progress is not None:
            progress(scans=1)
        if scan.pose is None:
            raise ValueError(f"{path}: scan {s_index} has no pose; the repeatability experiment needs poses "
                             f"(VERTEX2 or logged ones): {scan.meta.get('pose_source', 'none')}")
        traj.append(scan.pose)
        traj_index.append(s_index)
        if not chain_rule.offer(scan.pose[:2]):
            continue
        chain_index.append(s_index)
        if to_skip:
            to_skip -= 1
            continue
        t1 = time.perf_counter()
        detection = ge.detect_scan(scan, detector=cfg.detector.name, **det_kwargs)
        timings["detect_s"] += time.perf_counter() - t1
        feats = features_from_events(scan, detection, cfg.features.side, cfg.features.gaps)
        pending.append(LogScan(s_index, scan.pose, chain_rule.travel, feats,
                               _placements(scan, detection, feats, cfg, variants), scan.points()[scan.valid]))
        if len(pending) < wcfg.window:
            continue
        # a full window: score it, then drop the chain scans no later window uses
        t1 = time.perf_counter()
        windows.append(_score_window(len(windows), pending[:wcfg.window], cfg))
        timings["score_s"] += time.perf_counter() - t1
        pending = pending[wcfg.stride:]
        to_skip = max(0, wcfg.stride - wcfg.window)
        if progress is not None:
            progress(windows=1)
        if wcfg.max_windows is not None and len(windows) >= wcfg.max_windows:
            stopped = True
            break
    if not windows:
        travel = chain_rule.travel
        raise ValueError(f"{path}: {len(traj)} scans over {travel:.2f} m of travel give no window of {wcfg.window} "
                         f"scans >= {wcfg.spacing:g} m apart (needs >= {(wcfg.window - 1) * wcfg.spacing:g} m); "
                         f"lower --spacing")
    timings["total_s"] = time.perf_counter() - t0
    return LogRepeatabilityResult(run, reader.stats, windows, np.array(traj, dtype=np.float64),
                                  np.array(traj_index, dtype=np.int64), chain_index, stopped, timings)


# --------------------------------------------------------------------------- output
def write_log_repeatability(result: LogRepeatabilityResult, run_dir, figures: bool = True) -> dict:
    """``config.toml``, ``metrics.json``, ``run.json``, ``features.csv``, ``windows.csv``
    and (``figures``) ``windows.png`` into ``run_dir``; returns the metrics."""
    from experiments.results import write_json

    run_dir = Path(run_dir)
    (run_dir / "config.toml").write_text(dump_toml(result.config.to_dict()), encoding="utf-8")
    metrics = result.metrics()
    write_json(run_dir / "metrics.json", metrics)
    write_json(run_dir / "run.json", {"timings_s": result.timings, "gradedge_version": ge.__version__})
    radius = result.experiment.radius
    with open(run_dir / "features.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["window", "pose", "scan", "sample_index", "event_index", "kind", "bearing_rad", "range_m", "x_m",
                    "y_m", "D", "group", "group_size"])
        for win in result.windows:
            assoc = win.association(radius)
            for p, s in enumerate(win.scans):
                f = s.features
                for j in range(len(f)):
                    g = int(assoc.labels[p][j])
                    w.writerow([win.index, p, s.index, int(f.index[j]), int(f.event_index[j]), f.kind[j],
                                f"{f.bearing[j]:.6f}", f"{f.range[j]:.4f}", f"{f.xy[j, 0]:.4f}", f"{f.xy[j, 1]:.4f}",
                                "" if math.isnan(f.D[j]) else f"{f.D[j]:.3f}", g,
                                int(assoc.sizes[g]) if g >= 0 else 0])
    rows = result.window_rows()
    with open(run_dir / "windows.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()})
    if figures:
        save_log_figures(result, run_dir)
    return metrics


def plot_trajectory(ax, result: LogRepeatabilityResult):
    """The robot's path, each window's scans, and the best window (see :meth:`best_window`)."""
    ax.plot(result.trajectory[:, 0], result.trajectory[:, 1], "-", color="0.75", lw=0.8, label="path")
    best = result.best_window()
    for w in result.windows:
        xy = np.array([s.pose[:2] for s in w.scans])
        ax.plot(*xy.T, ".-", ms=3, lw=1.2, color="tab:red" if w is best else "tab:blue", alpha=1 if w is best else 0.5)
    ax.plot([], [], ".-", color="tab:blue", label=f"{len(result.windows)} windows")
    ax.plot([], [], ".-", color="tab:red", label=f"window {best.index} (right)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(result.config.windows.describe(), fontsize=8)
    ax.legend(loc="best", fontsize=7)


def plot_window_groups(ax, window: WindowRun, radius: float):
    """Fig. 12 style for one window: stars for groups from every scan, circles for ≥ 2."""
    from experiments.plots import _vehicle

    assoc = window.association(radius)
    n = len(window.scans)
    for s in window.scans:
        ax.plot(*s.candidates.T, ",", color="0.7")
        ax.plot(*s.features.xy.T, ".", ms=2.5, color="0.4")
        _vehicle(ax, s.pose, color="tab:green", size=0.25)
    if len(assoc.sizes):
        all_ = assoc.sizes == n
        two = (assoc.sizes >= 2) & ~all_
        ax.plot(*assoc.centres[two].T, "o", mfc="none", mec="tab:blue", ms=7,
                label=f"found from 2–{n - 1} scans ({int(two.sum())})")
        ax.plot(*assoc.centres[all_].T, "*", color="tab:red", ms=11, label=f"found from all {n} ({int(all_.sum())})")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"window {window.index}: scans {window.scan_indices}, radius {radius:g} m", fontsize=8)
    ax.legend(loc="upper right", fontsize=7)


def save_log_figures(result: LogRepeatabilityResult, run_dir) -> list[Path]:
    from experiments.plots import new_figure

    fig, (a, b) = new_figure(1, 2, figsize=(13, 6))
    plot_trajectory(a, result)
    plot_window_groups(b, result.best_window(), result.experiment.radius)
    path = Path(run_dir) / "windows.png"
    fig.savefig(path, dpi=130, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return [path]


def _fmt(v, digits=2):
    return "—" if v is None else f"{v:.{digits}f}"


def summary(metrics: dict) -> str:
    """The terminal table: all-poses counts and their ratio to chance first."""
    rd = metrics["read"]
    n = metrics["windows_config"]["window"]
    sp = metrics["features_per_scan"]
    lines = [
        f"{metrics['source']} ({rd['format']}): {rd['scans']} scans read, {rd['no_return']} no-returns -> +inf, "
        f"{rd['skipped']} bad lines skipped" + (" (lenient)" if rd["skipped"] else ""),
        f"variance model: {metrics['variance_model']['description']}",
        f"detector {metrics['detector']} {metrics['detector_config']}, features on the "
        f"{metrics['features_config']['side']} side, gaps {'counted' if metrics['features_config']['gaps'] else 'ignored'}",
        f"{metrics['n_windows']} {metrics['windows_config']['rule']}"
        + (" (stopped early)" if metrics["stopped_early"] else ""),
        f"features per scan: mean {_fmt(sp['mean'], 1)}, std {_fmt(sp['std'], 1)}, min {_fmt(sp['min'], 0)}, "
        f"max {_fmt(sp['max'], 0)}",
        "",
        "means over windows ± std across windows; ratio = mean count / mean chance",
        f"{'radius':>7}  {'all ' + str(n) + ' scans':>13}  {'chance':>11}  {'ratio':>5}   "
        f"{'≥ 2 scans':>13}  {'chance':>11}  {'ratio':>5}",
    ]

    def pm(row, key):
        s = row["spread"][key]["std"]
        return f"{row[key]:.2f} ± {_fmt(s)}"

    for row in metrics["by_radius"]:
        lines.append(f"{row['radius_m']:>6g}m  {pm(row, 'repeated_all'):>13}  {pm(row, 'chance_repeated_all'):>11}  "
                     f"{_fmt(row['ratio_all'], 1):>5}   {pm(row, 'repeated_at_least_two'):>13}  "
                     f"{pm(row, 'chance_repeated_at_least_two'):>11}  {_fmt(row['ratio_at_least_two'], 2):>5}")
    for name, v in metrics["variants"].items():
        top = next(r for r in v["by_radius"] if r["radius_m"] == metrics["radius_m"])
        lines.append(f"variant {name:14s}: all scans {top['repeated_all']:.2f} (chance {top['chance_repeated_all']:.2f}, "
                     f"ratio {_fmt(top['ratio_all'], 1)}), ≥ 2 scans {top['repeated_at_least_two']:.2f} "
                     f"(chance {top['chance_repeated_at_least_two']:.2f})")
    return "\n".join(lines)
