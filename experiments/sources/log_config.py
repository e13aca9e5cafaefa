"""How a real log is read and cut into windows: the ``[log]`` and ``[windows]`` tables.

A log run's ``config.toml`` (:class:`gradedge.experiments.run_config.RunConfig`) has the
``[experiment]``, ``[detector]`` and ``[features]`` tables plus ``[log]`` (the path and
:class:`ReadOptions`) and ``[windows]`` (:class:`WindowConfig`, the rule of
:mod:`gradedge.experiments.sources.log_windows`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import gradedge as ge
import gradedge.io as gio
from gradedge.experiments.config import ConfigError, check_number

__all__ = ["AUTO", "ReadOptions", "WindowConfig"]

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
