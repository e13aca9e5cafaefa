"""One config for every run: a simulated scene (2-D ladar or multi-beam sensor) or a real log.

Every run command reads and saves a :class:`RunConfig`; its ``config.toml`` has the
tables of :mod:`gradedge.experiments.config` and, by source::

    [experiment]   scene, scene_sha256, seed, radius, radii, chance_draws, truth_tolerance
    [detector]     name, gate, update, [detector.params]
    [features]     side, gaps
    [ladar]        a 2-D scene run: the 2-D ladar (gradedge.sim.LadarConfig)
    [sensor]       a 3-D scene run: a multi-beam sensor preset (SensorTable below)
    [log]          a log run: the path and the read options (ReadOptions)
    [windows]      a log run: how windows are cut along the path (WindowConfig)
    [protocol]     the per-feature repeatability protocol (ProtocolTable)

The source is the one the tables name: ``[log] path`` makes a log run (the scene and
the ladar are then unused and not saved), else ``[sensor]`` a 3-D scene run, else a
2-D one.  A 2-D scene run's file is exactly :meth:`ExperimentConfig.to_dict`'s, a log
run's has no scene and no ladar; so each saved config reads back as the run it was.
A saved 3-D run of an older version (one ``[repeatability3d]`` table) is read too.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from gradedge.experiments.config import (ConfigError, ExperimentConfig, apply_sets, check_number, check_tables,
                                         parse_set, read_toml)
from gradedge.experiments.sources.log_config import ReadOptions, WindowConfig
from gradedge.scenes.limits import MAX_EXTENT

__all__ = ["RunConfig", "SensorTable", "ProtocolTable", "load_run_config", "LEVEL_SENSORS", "PROTOCOL_DEFAULTS",
           "default_protocol"]

#: The sensor presets a 3-D run takes (:data:`gradedge.sim.sensors.SENSOR_PRESETS`): the level
#: ones, whose rings are cones about the vertical (what the 3-D truth needs; ``nodding`` is not).
#: Named here so that building the CLI's parser does not import the simulator.
LEVEL_SENSORS = ("vlp16", "hdl32e", "os1_64", "os1_128", "paper", "sick")


@dataclass(frozen=True)
class SensorTable:
    """The ``[sensor]`` table: a multi-beam sensor makes a scene run 3-D.

    Attributes
    ----------
    preset : str
        One of :data:`LEVEL_SENSORS`.
    height : float
        The sensor's height above z = 0 (m), > 0.
    crease_deg : float
        Dihedral angle beyond which a mesh edge is a true crease (deg, in (0, 180)).
    backend : str
        Ray casting: ``pybullet`` or ``embree`` (:class:`gradedge.sim.World`).
    block : int
        Columns a ring stream is fed at a time (the on-line delivery), >= 1.
    """

    preset: str = "vlp16"
    height: float = 1.8
    crease_deg: float = 60.0
    backend: str = "pybullet"
    block: int = 64

    def __post_init__(self):
        if self.preset not in LEVEL_SENSORS:
            from gradedge.sim.sensors import SENSOR_PRESETS

            if isinstance(self.preset, str) and self.preset in SENSOR_PRESETS:
                raise ConfigError(f"sensor {self.preset!r} is not level (a tilted mount or a nodding head): the 3-D "
                                  f"truth needs each ring to be a cone about the vertical; level presets: "
                                  f"{', '.join(LEVEL_SENSORS)}", table="sensor", key="preset")
            raise ConfigError(f"unknown sensor preset {str(self.preset)[:80]!r}; known level presets: "
                              f"{', '.join(LEVEL_SENSORS)}", table="sensor", key="preset")
        height = check_number(self.height, "sensor", "height", lo=0.0, lo_open=True)
        if height > MAX_EXTENT:  # the scenes' coordinate bound: a sensor above it sees no scene
            raise ConfigError(f"expected a height (m) of at most {MAX_EXTENT:g}, the scenes' extent, got {height!r}",
                              table="sensor", key="height")
        object.__setattr__(self, "height", height)
        crease = check_number(self.crease_deg, "sensor", "crease_deg", lo=0.0, lo_open=True)
        if not crease < 180.0:
            raise ConfigError(f"expected an angle in (0, 180) degrees, got {crease!r}", table="sensor",
                              key="crease_deg")
        object.__setattr__(self, "crease_deg", crease)
        if self.backend not in ("pybullet", "embree"):
            raise ConfigError(f"expected pybullet or embree, got {str(self.backend)[:80]!r}", table="sensor",
                              key="backend")
        object.__setattr__(self, "block", check_number(self.block, "sensor", "block", lo=1, integer=True))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


#: The ``[protocol]`` table's defaults (:class:`ProtocolTable`'s fields), read when a run's
#: config is made: what a run without a ``[protocol]`` table (or with some of its keys)
#: gets.  ``repeats`` 8 windows give κ's interval t(7 df); 200 draws per window and
#: cell, 1,600 a cell over the run; the table is :data:`gradedge.experiments.scoring.protocol.EPS_M`
#: × :data:`~gradedge.experiments.scoring.protocol.COUNTS`.
PROTOCOL_DEFAULTS = {"enabled": True, "repeats": 8, "eps_m": (0.05, 0.1, 0.2, 0.5, 1.0),
                     "counts": (5, 10, 20, 50, "all"), "draws": 200, "bootstrap": 1000}


def default_protocol() -> "ProtocolTable":
    """A :class:`ProtocolTable` of :data:`PROTOCOL_DEFAULTS`."""
    return ProtocolTable(**PROTOCOL_DEFAULTS)


@dataclass(frozen=True)
class ProtocolTable:
    """The ``[protocol]`` table: the per-feature repeatability protocol
    (:mod:`gradedge.experiments.scoring.protocol`), the run's headline.

    Attributes
    ----------
    enabled : bool
        Score it (False: only the paper's counts, as before the protocol).
    repeats : int
        A scene's noise realisations, one window each (>= 1): realisation 0 is the
        paper's experiment, the others what the interval resamples.  A log's windows
        are its own.
    eps_m : tuple of float
        Matching radii of the table (m, > 0); the headline's 0.2 m among them.
    counts : tuple
        Features per scan compared: whole numbers >= 1, and ``"all"``.
    draws : int
        Chance draws per window and cell (>= 2).
    bootstrap : int
        Bootstrap resamples of the windows (>= 2).
    poses_per_window : int or None
        A multi-beam scene's poses, in their order, in windows of this many (>= 2; the
        paper's 3-D counts are the first window's): a long sequence compared pose to
        nearby pose, its memory that of one window; unset (the default): every pose in
        each window (:class:`gradedge.experiments.sources.frames.SceneSource`).
    """

    enabled: bool = True
    repeats: int = 8
    eps_m: tuple = (0.05, 0.1, 0.2, 0.5, 1.0)
    counts: tuple = (5, 10, 20, 50, "all")
    draws: int = 200
    bootstrap: int = 1000
    poses_per_window: int | None = None

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"expected true or false, got {self.enabled!r}", table="protocol", key="enabled")
        object.__setattr__(self, "repeats", check_number(self.repeats, "protocol", "repeats", lo=1, integer=True))
        if self.repeats > 1000:  # each is a full simulation of the scene's poses
            raise ConfigError(f"expected at most 1000, got {self.repeats}", table="protocol", key="repeats")
        for key in ("eps_m", "counts"):
            if not isinstance(getattr(self, key), (list, tuple)) or not getattr(self, key):
                raise ConfigError(f"expected a non-empty list, got {getattr(self, key)!r}", table="protocol", key=key)
        eps = tuple(sorted({check_number(e, "protocol", "eps_m", lo=0.0, lo_open=True) for e in self.eps_m}))
        object.__setattr__(self, "eps_m", eps)
        counts = []
        for c in self.counts:
            if c != "all":
                c = check_number(c, "protocol", "counts", lo=1, integer=True)
            if c not in counts:
                counts.append(c)
        object.__setattr__(self, "counts", tuple(sorted(counts, key=lambda c: (c == "all", 0 if c == "all" else c))))
        object.__setattr__(self, "draws", check_number(self.draws, "protocol", "draws", lo=2, integer=True))
        object.__setattr__(self, "bootstrap", check_number(self.bootstrap, "protocol", "bootstrap", lo=2,
                                                          integer=True))
        for key, top in (("draws", 100_000), ("bootstrap", 100_000)):
            if getattr(self, key) > top:
                raise ConfigError(f"expected at most {top}, got {getattr(self, key)}", table="protocol", key=key)
        if self.poses_per_window is not None:
            object.__setattr__(self, "poses_per_window", check_number(self.poses_per_window, "protocol",
                                                                      "poses_per_window", lo=2, integer=True))

    def to_dict(self) -> dict:
        out = {"enabled": self.enabled, "repeats": self.repeats, "eps_m": list(self.eps_m),
               "counts": list(self.counts), "draws": self.draws, "bootstrap": self.bootstrap}
        if self.poses_per_window is not None:  # TOML has no null: unset is absent
            out["poses_per_window"] = self.poses_per_window
        return out

    def settings(self, experiment: ExperimentConfig):
        """The :class:`gradedge.experiments.pipeline.run.ProtocolSettings` of this table; the
        paper's radius and the truth tolerance are the experiment's."""
        from gradedge.experiments.pipeline.run import ProtocolSettings

        return ProtocolSettings(eps_m=self.eps_m, counts=tuple(None if c == "all" else c for c in self.counts),
                                draws=self.draws, bootstrap=self.bootstrap, paper_radius_m=experiment.radius,
                                truth_tolerance_m=experiment.truth_tolerance)


@dataclass(frozen=True)
class RunConfig:
    """Everything that determines a run, whatever its source (module docstring)."""

    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)
    sensor: SensorTable | None = None
    log: str | None = None
    read: ReadOptions = field(default_factory=ReadOptions)
    windows: WindowConfig = field(default_factory=WindowConfig)
    protocol: ProtocolTable = field(default_factory=lambda: default_protocol())

    @property
    def kind(self) -> str:
        """``"log"``, ``"scene3d"`` or ``"scene"``."""
        return "log" if self.log is not None else ("scene3d" if self.sensor is not None else "scene")

    @property
    def dimension(self) -> int:
        return 3 if self.kind == "scene3d" else 2

    def to_dict(self) -> dict:
        """The TOML tables of this run (module docstring: only the source's tables)."""
        e = self.experiment
        if self.kind == "scene":
            return {**e.to_dict(), "protocol": self.protocol.to_dict()}
        head = {"seed": e.seed, "radius": e.radius, "radii": list(e.radii), "chance_draws": e.chance_draws,
                "truth_tolerance": e.truth_tolerance}
        tables = {"detector": e.detector.table(),
                  "features": dataclasses.asdict(e.features)}
        if self.kind == "scene3d":
            scene = {"scene": e.scene, **({} if e.scene_sha256 is None else {"scene_sha256": e.scene_sha256})}
            return {"experiment": {**scene, **head}, **tables, "sensor": self.sensor.to_dict(),
                    "protocol": self.protocol.to_dict()}
        head.pop("truth_tolerance")  # a log has no truth
        log = {"path": self.log} | self.read.to_dict()
        return {"experiment": head, **tables, "log": log, "windows": self.windows.to_dict(),
                "protocol": self.protocol.to_dict()}

    @classmethod
    def from_dict(cls, data: dict, source: str | None = None) -> "RunConfig":
        data = dict(data)
        if "repeatability3d" in data:
            data = _from_old_3d(data, source)
        check_tables(data, {"experiment", "detector", "features", "ladar", "sensor", "log", "windows", "protocol",
                            "compare"}, source)
        compare_table(data, source)  # checked; read by gradedge compare alone (its detectors)
        data.pop("compare", None)
        log = data.pop("log", {})
        windows = data.pop("windows", {})
        sensor = data.pop("sensor", None)
        protocol = data.pop("protocol", {})
        try:
            if sensor is not None and "preset" not in sensor:
                raise ConfigError("a [sensor] table makes the run 3-D and needs its preset (--sensor PRESET or "
                                  f"sensor.preset; one of {', '.join(LEVEL_SENSORS)})", table="sensor", key="preset")
            for table, body, known in (("log", log, {f.name for f in dataclasses.fields(ReadOptions)} | {"path"}),
                                       ("windows", windows, {f.name for f in dataclasses.fields(WindowConfig)}),
                                       ("sensor", sensor or {}, {f.name for f in dataclasses.fields(SensorTable)}),
                                       ("protocol", protocol, {f.name for f in dataclasses.fields(ProtocolTable)})):
                for key in body:
                    if key not in known:
                        raise ConfigError(f"unknown key; expected one of {', '.join(sorted(known))}", table=table,
                                          key=key)
            log = dict(log)
            path = log.pop("path", None)
            if path is not None and (not isinstance(path, str) or not path):
                raise ConfigError(f"expected a path, got {path!r}", table="log", key="path")
            return cls(experiment=ExperimentConfig.from_dict(data, source=source),
                       sensor=None if sensor is None else SensorTable(**sensor), log=path,
                       read=ReadOptions(**log), windows=WindowConfig(**windows),
                       protocol=ProtocolTable(**{**PROTOCOL_DEFAULTS, **protocol}))
        except ConfigError as exc:
            if source is not None and exc.file is None:
                raise ConfigError(str(exc), file=source) from None
            raise

    def replace(self, *, log=None, experiment=None, read=None, windows=None, sensor=None,
                protocol=None) -> "RunConfig":
        """A copy; ``experiment`` takes :meth:`ExperimentConfig.replace` keywords, ``read``,
        ``windows``, ``sensor`` and ``protocol`` dicts of fields (``None`` values ignored
        everywhere; ``sensor={"preset": P}`` on a 2-D run makes it 3-D)."""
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
        sen = self.sensor
        if clean(sensor):
            sen = SensorTable(**{**(dataclasses.asdict(sen) if sen is not None else {}), **clean(sensor)})
        pro = dataclasses.replace(self.protocol, **clean(protocol)) if clean(protocol) else self.protocol
        return RunConfig(experiment=exp, sensor=sen, log=self.log if log is None else str(log), read=rd,
                         windows=win, protocol=pro)

    def pinned(self) -> "RunConfig":
        """What a run saves: the scene pinned (:meth:`ExperimentConfig.pinned`) for a scene run,
        the log's path made absolute for a log run (a saved config, or a golden blessed from
        it, then names the same file from any folder)."""
        if self.kind == "log":
            from pathlib import Path

            return dataclasses.replace(self, log=str(Path(self.log).resolve()))
        return dataclasses.replace(self, experiment=self.experiment.pinned())

    def check(self) -> "RunConfig":
        """Validate what construction leaves to the run: the 2-D ladar table (it imports
        the simulator), and that no table is given that the source would not use (log
        options on a scene run); returns self."""
        if self.kind != "log":
            for table, value, default in (("log", self.read, ReadOptions()), ("windows", self.windows,
                                                                              WindowConfig())):
                if value != default:
                    raise ConfigError(f"[{table}] options apply to a log run only; this is a scene run (give the "
                                      f"log: --log LOG or [log] path)", table=table)
        if self.kind != "scene3d" and self.protocol.poses_per_window is not None:
            raise ConfigError("groups a multi-beam scene's poses into windows (a run with a [sensor]); a 2-D "
                              "scene's paper counts score every pose against its truth, a log's windows are "
                              "[windows]'", table="protocol", key="poses_per_window")
        if self.kind == "log" and self.sensor is not None:
            raise ConfigError("a [sensor] is for simulated scenes: a log brings its own scans (drop the table, "
                              "or the log)", table="sensor")
        if self.kind != "scene" and self.experiment.ladar:
            # a 2-D ladar's table on a run that has no 2-D ladar: refused unless it is the default's
            from gradedge.sim import LadarConfig

            try:
                default = self.experiment.ladar_config() == LadarConfig()
            except ConfigError:  # a partial table (a noise key without its model): not this run's either
                default = False
            if not default:
                what = "a log brings its own scans" if self.kind == "log" else "a [sensor] run uses its preset"
                raise ConfigError(f"[ladar] is the 2-D ladar of a scene run; {what} (drop the [ladar] keys)",
                                  table="ladar")
        if self.kind == "scene":
            self.experiment.ladar_config()
        return self


def _from_old_3d(data: dict, source) -> dict:
    """The tables of a 3-D run's config.toml as written before :class:`RunConfig` (one
    ``[repeatability3d]`` table)."""
    if set(data) != {"repeatability3d"}:
        raise ConfigError("a [repeatability3d] table (an older 3-D run's config) cannot be combined with other "
                          "tables", file=source, table="repeatability3d")
    old = dict(data["repeatability3d"])
    known = {"scene", "sensor", "sensor_height", "detector", "gate", "seed", "radius", "radii", "draws", "crease_deg",
             "tolerance", "backend", "block"}
    for key in old:
        if key not in known:
            raise ConfigError(f"unknown key; expected one of {', '.join(sorted(known))}", file=source,
                              table="repeatability3d", key=key)
    experiment = {k: old[k] for k in ("scene", "seed", "radius", "radii") if k in old}
    experiment |= {new: old[k] for k, new in (("draws", "chance_draws"), ("tolerance", "truth_tolerance")) if k in old}
    detector = {"name": old.get("detector", "gradient")} | ({"gate": old["gate"]} if "gate" in old else {})
    sensor = {new: old[k] for k, new in (("sensor", "preset"), ("sensor_height", "height"), ("crease_deg", "crease_deg"),
                                          ("backend", "backend"), ("block", "block")) if k in old}
    return {"experiment": experiment, "detector": detector, "sensor": sensor}


def load_run_config(path=None, sets=(), *, scene: str | None = None, log: str | None = None,
                    sensor: str | None = None, **experiment) -> RunConfig:
    """A :class:`RunConfig` from TOML (defaults when ``path`` is None), then ``--set``
    strings (:func:`gradedge.experiments.config.apply_sets`), then the flags: ``scene``
    (a scene run, the log dropped), ``log`` (a log run), ``sensor`` (a preset: the
    scene run is 3-D) and the ``[experiment]`` keys (``seed=``, ``radius=``; None
    values ignored).  The 2-D ladar table is checked whole (:meth:`RunConfig.check`)."""
    if scene is not None and log is not None:
        raise ConfigError("--scene and --log exclude each other: a log brings its own scans")
    if log is not None and sensor is not None:
        raise ConfigError("--sensor is for simulated scenes: a log brings its own scans (drop --sensor or --log)")
    where = str(path) if path is not None else None
    data = {} if path is None else read_toml(path)
    config = RunConfig.from_dict(data, source=where)
    if sets:
        try:  # the file's [ladar] is resolved (so checked) here: a refusal names the file
            tables = config.to_dict()
        except ConfigError as exc:
            raise ConfigError(str(exc), file=where) from None
        if config.kind == "scene":  # the [ladar] table as given (as load_config applies sets to it)
            tables["ladar"] = {**config.experiment.ladar, "noise": tables["ladar"]["noise"]}
        changed = RunConfig.from_dict(apply_sets(tables, sets), source="--set")
        e = changed.experiment
        if e.scene != config.experiment.scene and e.scene_sha256 == config.experiment.scene_sha256:
            e = dataclasses.replace(e, scene_sha256=None)  # the old scene's
        config = dataclasses.replace(changed, experiment=e)
    if scene is not None:
        config = dataclasses.replace(config, log=None).replace(experiment={"scene": scene})
    if log is not None:
        config = config.replace(log=log)
    if sensor is not None:
        config = config.replace(sensor={"preset": sensor})
    config = config.replace(experiment=experiment)
    refuse_unused_sets(config.kind, sets)
    try:  # the ladar table's own checks, naming the file or --set
        return config.check()
    except ConfigError as exc:
        raise ConfigError(str(exc), file=where if not sets else "--set") from None


def compare_table(data: dict, source: str | None = None) -> dict:
    """The ``[compare]`` table of config tables ``data`` (a compare's saved config: the
    compared ``detectors`` and each one's own ``sets``, ``NAME.KEY=VALUE``), checked; {}
    when there is none.  Only ``gradedge compare`` reads it; a single run's command runs
    the config's ``[detector]``."""
    table = data.get("compare", {})
    for key, value in table.items():
        if key not in ("detectors", "sets"):
            raise ConfigError("unknown key; expected detectors or sets", file=source, table="compare", key=key)
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise ConfigError(f"expected a list of strings, got {value!r}", file=source, table="compare", key=key)
    return table


#: ``--set`` keys a log run does not read: the scene, its truth and its realisations (a
#: log's scans are the log's).  Given in a file (a scene run's saved config reused on a
#: log) they are left alone; given on the command line or in a sweep, they are refused.
SCENE_ONLY_KEYS = ("experiment.scene", "experiment.scene_sha256", "experiment.truth_tolerance", "protocol.repeats")


def refuse_unused_sets(kind: str, sets) -> None:
    """A :class:`ConfigError` for a ``--set`` key that a run of ``kind`` ("scene",
    "scene3d", "log") would not read (:data:`SCENE_ONLY_KEYS` on a log run): it would
    run, and save, as if the key did something."""
    if kind != "log":
        return

    def keys(prefix, value):  # a table's value (protocol={repeats=3}) sets each of its keys
        if isinstance(value, dict):
            for k, v in value.items():
                yield from keys(f"{prefix}.{k}", v)
        yield prefix

    for text in sets or ():
        parts, value = parse_set(text)
        for key in keys(".".join(parts), value):
            if key in SCENE_ONLY_KEYS:
                raise ConfigError(f"--set {key}: a log run does not read it (its scans, poses and windows are "
                                  f"the log's); it applies to simulated scenes")
