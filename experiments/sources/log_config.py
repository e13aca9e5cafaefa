"""How a real-data run is configured: read options, windows, the run's TOML.

A log run's ``config.toml`` has the simulated run's ``[experiment]``,
``[detector]`` and ``[features]`` tables (:mod:`gradedge.experiments.config`) plus ``[log]``
(path and :class:`ReadOptions`) and ``[windows]`` (:class:`WindowConfig`, the rule
of :mod:`gradedge.experiments.sources.log_windows`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import gradedge as ge
import gradedge.io as gio
from gradedge.experiments.config import ConfigError, ExperimentConfig, check_number, apply_sets, read_toml

__all__ = ["AUTO", "ReadOptions", "WindowConfig", "LogRunConfig", "load_log_config"]

def _sigma_text(model: gio.VarianceModel) -> str:
    """The ``--range-sigma`` form of a model, which :meth:`VarianceModel.parse` reads back."""
    return repr(model.sigma0) if model.sigma_slope == 0.0 else f"{model.sigma0!r}+{model.sigma_slope!r}r"


#: ``range_sigma`` value that estimates the noise from the log itself.
AUTO = "auto"


@dataclass(frozen=True)
class ReadOptions:
    """How a log or bag is read (the options of :func:`gradedge.io.open_scans`).

    ``range_sigma`` is the range noise the detector assumes for every reading:
    ``"auto"`` (the default) estimates it from the log (:meth:`resolve`,
    :func:`gradedge.estimate_range_sigma`); otherwise a
    :class:`~gradedge.io.VarianceModel` or its text form, σ in m (``"0.01"``,
    ``"0.01+0.002r"``).  ``topic`` and ``pose_topic`` are for bags (the LaserScan and
    the odometry or ``/tf`` topic; ``pose_topic = "none"`` reads no poses).  ``None``
    options are left to the reader.
    """

    range_sigma: gio.VarianceModel | str = AUTO
    lenient: bool = False
    topic: str | None = None
    pose_topic: str | None = None
    poses: str | None = None
    laser: str | None = None
    range_max: float | None = None

    def __post_init__(self):
        v = self.range_sigma
        if v is None:
            v = AUTO
        elif isinstance(v, str) and v.strip().lower() == AUTO:
            v = AUTO
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            try:
                v = gio.VarianceModel.constant(float(v)).check_sensible()
            except ValueError as exc:
                raise ConfigError(str(exc), table="log", key="range_sigma") from None
        elif isinstance(v, str):
            try:
                v = gio.VarianceModel.parse(v)
            except ValueError as exc:
                raise ConfigError(f"{exc} (or 'auto')", table="log", key="range_sigma") from None
        elif not isinstance(v, gio.VarianceModel):
            raise ConfigError(f"expected 'auto' or a noise model such as '0.01+0.002r' (m), got {v!r}", table="log",
                              key="range_sigma")
        object.__setattr__(self, "range_sigma", v)
        if not isinstance(self.lenient, bool):
            raise ConfigError(f"expected true or false, got {self.lenient!r}", table="log", key="lenient")
        for key in ("topic", "pose_topic", "poses", "laser"):
            value = getattr(self, key)
            if value is not None and not isinstance(value, str):
                raise ConfigError(f"expected a string, got {value!r}", table="log", key=key)
        if self.range_max is not None:
            object.__setattr__(self, "range_max",
                               check_number(self.range_max, "log", "range_max", lo=0.0, lo_open=True))

    @property
    def auto(self) -> bool:
        return self.range_sigma == AUTO

    def resolve(self, path) -> tuple["ReadOptions", dict | None]:
        """These options with ``range_sigma`` a model: estimated from ``path`` when
        ``"auto"`` (one extra streaming pass over at most
        :data:`ESTIMATE_SCANS` scans).  Returns ``(options, estimate)``, the estimate's
        ``to_dict()`` or None when σ was given."""
        if not self.auto:
            return self, None
        try:
            estimate = ge.estimate_range_sigma(self._open(path, gio.DEFAULT_VARIANCE), max_scans=ESTIMATE_SCANS)
        except gio.LogError:
            raise
        except ValueError as exc:  # too little data: say which file, and what to do instead
            raise gio.LogError(path, None, f"cannot estimate the range noise (range_sigma 'auto'): {exc}; "
                                           f"give it (--range-sigma SIGMA)") from None
        return dataclasses.replace(self, range_sigma=gio.VarianceModel.constant(estimate.sigma)), estimate.to_dict()

    def open(self, path):
        """A streaming reader for ``path`` (see :func:`gradedge.io.open_scans`); ``range_sigma``
        must be resolved (:meth:`resolve`)."""
        if self.auto:
            raise ValueError("range_sigma 'auto' must be resolved against the log first (ReadOptions.resolve)")
        return self._open(path, self.range_sigma)

    def _open(self, path, variance):
        return gio.open_scans(path, variance=variance, lenient=self.lenient, topic=self.topic,
                              pose_topic=self.pose_topic, poses=self.poses, laser=self.laser, range_max=self.range_max)

    def to_dict(self) -> dict:
        """TOML-ready: σ in its text form (or "auto"), unset options left out."""
        out = {"range_sigma": AUTO if self.auto else _sigma_text(self.range_sigma), "lenient": self.lenient}
        out.update({k: getattr(self, k) for k in ("topic", "pose_topic", "poses", "laser", "range_max")
                    if getattr(self, k) is not None})
        return out


#: Scans read for the ``auto`` noise estimate: the first ones of the log.
ESTIMATE_SCANS = 200


@dataclass(frozen=True)
class WindowConfig:
    """How windows of scans are chosen along the trajectory (:mod:`gradedge.experiments.sources.log_windows`)."""

    spacing: float = 1.0
    window: int = 5
    stride: int | None = None
    max_windows: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "spacing", check_number(self.spacing, "windows", "spacing", lo=0.0))
        object.__setattr__(self, "window", check_number(self.window, "windows", "window", lo=2, integer=True))
        stride = self.window if self.stride is None else check_number(self.stride, "windows", "stride", lo=1,
                                                                   integer=True)
        object.__setattr__(self, "stride", stride)
        if self.max_windows is not None:
            object.__setattr__(self, "max_windows", check_number(self.max_windows, "windows", "max_windows", lo=1,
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
    ``[features]`` (as :mod:`gradedge.experiments.config`), ``[log]`` (path and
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


def load_log_config(path=None, sets=()) -> LogRunConfig:
    """Read a :class:`LogRunConfig` from TOML (a simulated run's config is accepted too:
    its scene and ladar tables are validated and unused); defaults when ``path`` is None;
    then ``--set`` strings (:func:`gradedge.experiments.config.apply_sets`)."""
    config = LogRunConfig() if path is None else LogRunConfig.from_dict(read_toml(path), source=str(path))
    if sets:
        config = LogRunConfig.from_dict(apply_sets(config.to_dict(), sets), source="--set")
    return config


