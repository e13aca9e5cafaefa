"""Typed, validated experiment configuration, read from and written to TOML.

A config file has up to four tables, every key optional (defaults below)::

    [experiment]
    scene = "paper_outdoor"    # a shipped scene name or a path to a scene file
    scene_sha256 = "..."       # optional: the scene file's content; a run refuses another (saved by every run)
    seed = 0                   # seeds the scans (one stream per pose) and the chance draws
    radius = 1.0               # association radius of footnote 5 (m)
    radii = [0.1, 0.2, 0.5, 1.0]
    chance_draws = 200         # random draws of each chance level (>= 2)
    truth_tolerance = 0.3      # a feature within this of a true discontinuity matches it (m)

    [detector]
    name = "gradient"          # gradient | unscented | planar | range_jump | breakpoint | curvature | split_merge
                               # | null | random | module:Class | an installed plugin (docs/plugins.md)
    gate = 16.0                # the detector's own threshold; omitted: its default (16 gradient, 9 planar)
    update = "both"            # gradient and unscented only: both | nearer
    [detector.params]          # any other keyword of the detector's class

    [features]
    side = "near"              # near | far: which side of a jump a feature is placed on
    gaps = true                # count edges against open sky (gap/resume events)

    [ladar]                    # any field of gradedge.sim.LadarConfig; angles also as <name>_deg
    angle_increment_deg = 0.25

A run saves its config with the scene pinned (:meth:`ExperimentConfig.pinned`): a
scene file as its resolved absolute path, so that the saved config runs the same from
any folder, and every scene with the SHA-256 of its file, so that running the saved
config again on a scene whose content changed is refused instead of answered.

Validation lives here, in one place: an unknown table or key, a wrong type or an
out-of-range value raises :class:`ConfigError` naming the file, the table and the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gradedge.errors import GradedgeError, PluginError
from gradedge.experiments.detector_keys import no_update_rule, parameters, takes_update
from gradedge.experiments.ladar_followers import follow_again
from gradedge.io.base import read_small_file

__all__ = ["ConfigError", "ExperimentConfig", "DetectorConfig", "FeatureConfig", "load_config", "read_toml",
           "dump_toml", "apply_sets", "parse_set", "detector_with_sets", "check_number", "toml_value", "pin_scene"]


class ConfigError(GradedgeError):
    """A configuration that cannot be used; the message names file, table and key."""

    def __init__(self, message: str, file: str | None = None, table: str | None = None, key: str | None = None):
        where = ": ".join(str(p) for p in (file, f"[{table}]" if table else None, key) if p)
        super().__init__(f"{where}: {message}" if where else message)
        self.file, self.table, self.key = file, table, key


def check_number(value, table, key, lo=None, lo_open=False, integer=False):
    """``value`` of key ``key`` of table ``table`` as a float (an int if ``integer``), or
    :class:`ConfigError` naming both: not a number (a bool is not one), not finite, or
    below ``lo`` (``<= lo`` refused too when ``lo_open``)."""
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type:
        raise ConfigError(f"expected {'an integer' if integer else 'a number'}, got {value!r}", table=table, key=key)
    if not math.isfinite(value):
        raise ConfigError(f"expected a finite number, got {value!r}", table=table, key=key)
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise ConfigError(f"expected a value {'>' if lo_open else '>='} {lo}, got {value!r}", table=table, key=key)
    return value if integer else float(value)


#: The largest seed: TOML's largest integer (a config.toml holds the seed).
MAX_SEED = 2**63 - 1


@dataclass(frozen=True)
class DetectorConfig:
    """Which detector runs, and its parameters."""

    name: str = "gradient"
    gate: float | None = None
    update: str = "both"
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        import inspect

        from gradedge import resolve_detector

        if not isinstance(self.name, str):
            raise ConfigError(f"must be a detector name (a string), got {self.name!r}", table="detector", key="name")
        try:
            spec = resolve_detector(self.name)
        except GradedgeError as exc:
            raise ConfigError(str(exc), table="detector", key="name") from None
        cls = spec.factory
        try:
            signature = inspect.signature(cls)
        except (TypeError, ValueError):
            raise ConfigError(f"detector {self.name!r} ({spec.origin}) has no inspectable signature; expected "
                              f"(angle_increment, gate=..., range_min=..., range_max=..., **params)",
                              table="detector", key="name") from None
        if self.gate is None:
            gate = signature.parameters.get("gate")
            object.__setattr__(self, "gate", None if gate is None or gate.default is inspect.Parameter.empty
                               else gate.default)
        if self.gate is not None:
            object.__setattr__(self, "gate", check_number(self.gate, "detector", "gate", lo=0.0, lo_open=True))
        if self.update not in ("nearer", "both"):
            raise ConfigError(f"expected 'nearer' or 'both', got {self.update!r}", table="detector", key="update")
        if self.update != "both" and "update" not in signature.parameters:
            # a file's key that does nothing (an earlier version saved it for every detector):
            # said, and dropped, so that what is saved is what ran; a --set of it is refused
            # (apply_sets)
            import logging

            logging.getLogger("gradedge").warning(f"[detector] update = {self.update!r} ignored: "
                                                  f"{no_update_rule(self.name)}")
            object.__setattr__(self, "update", "both")
        if not isinstance(self.params, dict):
            raise ConfigError(f"expected a table, got {self.params!r}", table="detector", key="params")
        accepted = set(signature.parameters) - {"angle_increment", "gate", "range_min", "range_max"}
        for key in self.params:
            if key not in accepted or key == "update":
                raise ConfigError(f"not a parameter of detector {self.name!r}; expected one of "
                                  f"{', '.join(sorted(accepted - {'update'})) or '(none)'}",
                                  table="detector.params", key=key)
        try:
            spec.make(0.01, **self.kwargs())
        except PluginError as exc:  # a plugin's constructor refused them: its message names it already
            raise ConfigError(str(exc), table="detector") from None
        except ValueError as exc:  # the detector's own constructor refused them
            origin = "" if spec.origin == self.name else f" ({spec.origin})"
            raise ConfigError(f"detector {self.name!r}{origin} refused its parameters: {exc}",
                              table="detector") from None

    def kwargs(self) -> dict:
        """Keyword arguments for :func:`gradedge.make_detector`."""
        kw = dict(self.params)
        if self.gate is not None:
            kw["gate"] = self.gate
        if self.takes_update:
            kw["update"] = self.update
        return kw

    @property
    def takes_update(self) -> bool:
        """Whether the detector has the EKF update rule parameter (the gradient family)."""
        return self.takes("update")

    def table(self) -> dict:
        """The ``[detector]`` table a run saves: what ran, ``update`` only for a detector
        that has the rule (it reads nothing else)."""
        return {k: v for k, v in dataclasses.asdict(self).items()
                if v is not None and (k != "update" or self.takes_update)}

    def takes(self, parameter: str) -> bool:
        """Whether the detector's class has a keyword ``parameter``."""
        from gradedge import resolve_detector

        return parameter in parameters(resolve_detector(self.name).factory)


@dataclass(frozen=True)
class FeatureConfig:
    """Where a detected break is placed in the world, and which breaks count."""

    side: str = "near"
    gaps: bool = True

    def __post_init__(self):
        if self.side not in ("near", "far"):
            raise ConfigError(f"expected 'near' or 'far', got {self.side!r}", table="features", key="side")
        if not isinstance(self.gaps, bool):
            raise ConfigError(f"expected true or false, got {self.gaps!r}", table="features", key="gaps")


def pin_scene(scene: str, sha256: str | None = None) -> tuple[str, str]:
    """The scene a config names, pinned: (``scene`` as a shipped name, or a file's resolved
    absolute path; the SHA-256 of the file's bytes, 64 hex digits).

    A relative path is resolved against the current folder (as the loader reads it),
    a symlink to its real file.  With ``sha256`` given, the file's content must still be
    that: else a :class:`ConfigError` naming ``[experiment] scene_sha256`` and the file.
    An unknown name or a missing file is the loader's :class:`~gradedge.scenes.SceneError`.
    """
    import hashlib

    from gradedge.scenes import SceneError, scene_path

    path = scene_path(scene)
    try:
        data = read_small_file(path)
    except OSError as exc:
        raise SceneError(f"cannot read scene file: {exc.strerror}", file=str(path)) from None
    digest = hashlib.sha256(data).hexdigest()
    named = not (scene.endswith(".toml") or "/" in scene or "\\" in scene)  # as scene_path tells them apart
    resolved = scene if named else str(path.resolve())
    if sha256 is not None and sha256 != digest:
        raise ConfigError(f"the scene file {path.resolve()} has changed since this config was saved (its sha256 is "
                          f"{digest[:12]}..., the config's {sha256[:12]}...); restore it, or remove scene_sha256 to "
                          f"run the scene as it is now", table="experiment", key="scene_sha256")
    return resolved, digest


#: Most chance draws a config may ask for: 1e5 draws of the default run already take
#: minutes; 1e8 would take days.
MAX_CHANCE_DRAWS = 100_000


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that determines a repeatability run; saved resolved with its results."""

    scene: str = "paper_outdoor"
    seed: int = 0
    #: The SHA-256 (hex) the scene file must have; None: not checked (see :meth:`pinned`).
    scene_sha256: str | None = None
    radius: float = 1.0
    radii: tuple = (0.1, 0.2, 0.5, 1.0)
    chance_draws: int = 200
    truth_tolerance: float = 0.3
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    ladar: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.scene, str) or not self.scene:
            raise ConfigError(f"expected a scene name or path, got {self.scene!r}", table="experiment", key="scene")
        if self.scene_sha256 is not None and not (isinstance(self.scene_sha256, str) and len(self.scene_sha256) == 64
                                                  and set(self.scene_sha256) <= set("0123456789abcdef")):
            raise ConfigError(f"expected the scene file's SHA-256 as 64 lowercase hex digits, got "
                              f"{str(self.scene_sha256)[:80]!r}", table="experiment", key="scene_sha256")
        object.__setattr__(self, "seed", check_number(self.seed, "experiment", "seed", lo=0, integer=True))
        if self.seed > MAX_SEED:  # the saved config.toml must read back, in any TOML reader
            raise ConfigError(f"expected at most 2**63 - 1 (TOML's largest integer), got {self.seed}",
                              table="experiment", key="seed")
        object.__setattr__(self, "radius", check_number(self.radius, "experiment", "radius", lo=0.0, lo_open=True))
        if not isinstance(self.radii, (list, tuple)) or not self.radii:
            raise ConfigError(f"expected a non-empty list of radii (m), got {self.radii!r}", table="experiment",
                              key="radii")
        radii = sorted({check_number(r, "experiment", "radii", lo=0.0, lo_open=True) for r in self.radii}
                       | {self.radius})
        object.__setattr__(self, "radii", tuple(radii))
        object.__setattr__(self, "chance_draws", check_number(self.chance_draws, "experiment", "chance_draws", lo=2,
                                                         integer=True))
        if self.chance_draws > MAX_CHANCE_DRAWS:
            raise ConfigError(f"expected at most {MAX_CHANCE_DRAWS} draws (each is an association of every "
                              f"window), got {self.chance_draws}", table="experiment", key="chance_draws")
        object.__setattr__(self, "truth_tolerance", check_number(self.truth_tolerance, "experiment", "truth_tolerance",
                                                            lo=0.0, lo_open=True))
        if not isinstance(self.ladar, dict):
            raise ConfigError(f"expected a table, got {self.ladar!r}", table="ladar")

    def ladar_config(self):
        """The ``[ladar]`` table as a validated :class:`gradedge.sim.LadarConfig`.

        Checked here rather than at construction so that runs on real logs, which
        carry an ExperimentConfig but simulate nothing, never import the simulator;
        :func:`load_config` calls it, so a simulated run's file is still checked whole.
        """
        from gradedge.io import MAX_ANGLE_INCREMENT
        from gradedge.sim import LadarConfig

        try:
            ladar = LadarConfig.from_dict(self.ladar)
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc), table="ladar") from None
        if not ladar.angle_increment < MAX_ANGLE_INCREMENT:  # the ladar casts it; no detector takes its scans
            if "angle_increment_deg" in self.ladar:  # in the unit the user gave it
                raise ConfigError(f"expected below 30° between samples (the detectors' bound), got "
                                  f"{self.ladar['angle_increment_deg']!r}", table="ladar", key="angle_increment_deg")
            raise ConfigError(f"expected below π/6 = {MAX_ANGLE_INCREMENT:.4f} rad between samples (the detectors' "
                              f"bound), got {ladar.angle_increment!r}", table="ladar", key="angle_increment")
        return ladar

    def pinned(self) -> "ExperimentConfig":
        """This config with its scene pinned (:func:`pin_scene`): what a run saves.  A
        :class:`ConfigError` when :attr:`scene_sha256` is set and the file no longer has it."""
        scene, digest = pin_scene(self.scene, self.scene_sha256)
        return dataclasses.replace(self, scene=scene, scene_sha256=digest)

    def replace(self, **changes) -> "ExperimentConfig":
        """A copy with top-level fields changed (``detector=``/``features=`` take dicts too);
        another scene drops :attr:`scene_sha256` (it was the old scene's) unless given."""
        if changes.get("scene", self.scene) != self.scene:
            changes.setdefault("scene_sha256", None)
        for key in ("detector", "features"):
            if isinstance(changes.get(key), dict):
                cls = DetectorConfig if key == "detector" else FeatureConfig
                base = dataclasses.asdict(getattr(self, key))
                if key == "detector" and changes[key].get("name", self.detector.name) != self.detector.name:
                    # another detector: its own gate and parameters, not the old one's; the
                    # update rule carried to another of the gradient family only
                    base = {"update": base["update"]} if takes_update(changes[key]["name"]) else {}
                changes[key] = cls(**{**base, **changes[key]})
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """The resolved config as TOML tables (the ladar table fully resolved)."""
        ladar = self.ladar_config().to_dict()
        return {
            "experiment": {"scene": self.scene,
                           **({} if self.scene_sha256 is None else {"scene_sha256": self.scene_sha256}),
                           "seed": self.seed, "radius": self.radius, "radii": list(self.radii),
                           "chance_draws": self.chance_draws, "truth_tolerance": self.truth_tolerance},
            "detector": self.detector.table(),
            "features": dataclasses.asdict(self.features),
            "ladar": ladar,
        }

    @classmethod
    def from_dict(cls, data: dict, source: str | None = None) -> "ExperimentConfig":
        # a saved run's [protocol] table is the run's (gradedge.experiments.run_config), not this config's
        data = {k: v for k, v in data.items() if k != "protocol"}
        check_tables(data, {"experiment", "detector", "features", "ladar"}, source)
        kwargs: dict[str, Any] = {}
        try:
            for table, target in (("detector", DetectorConfig), ("features", FeatureConfig)):
                body = data.get(table, {})
                known = {f.name for f in dataclasses.fields(target)}
                for key in body:
                    if key not in known:
                        # a detector's own parameter goes under [detector.params]: say so where one is given
                        hint = (f" (a detector's own parameter goes under [detector.params]: detector.params.{key})"
                                if table == "detector" else "")
                        raise ConfigError(f"unknown key; expected one of {', '.join(sorted(known))}{hint}",
                                          table=table, key=key)
                kwargs[table] = target(**body)
            body = data.get("experiment", {})
            known = {"scene", "scene_sha256", "seed", "radius", "radii", "chance_draws", "truth_tolerance"}
            for key in body:
                if key not in known:
                    raise ConfigError(f"unknown key; expected one of {', '.join(sorted(known))}", table="experiment",
                                      key=key)
            return cls(**body, **kwargs, ladar=dict(data.get("ladar", {})))
        except ConfigError as exc:
            if source is not None and exc.file is None:
                raise ConfigError(str(exc), file=source) from None
            raise


def read_toml(path: str | Path) -> dict:
    """The tables of a TOML file; :class:`ConfigError` naming the file if unreadable."""
    path = Path(path)
    try:
        raw = read_small_file(path)
    except OSError as exc:
        raise ConfigError(f"cannot read config: {exc.strerror}", file=str(path)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not a UTF-8 text (TOML) file: undecodable byte at offset {exc.start}",
                          file=str(path)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", file=str(path)) from None


def parse_set(text: str) -> tuple[list[str], Any]:
    """``KEY=VALUE`` of ``--set`` as (dotted key split, value).

    The value is read as a TOML value (``16``, ``1e-2``, ``true``, ``[0.1, 0.5]``,
    ``"text"``); anything that is not one is taken as a bare string, so
    ``detector.name=planar`` needs no quotes.
    """
    key, sep, raw = str(text).partition("=")
    key = key.strip()
    parts = key.split(".")
    if not sep or not key or any(not p for p in parts):
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE with a dotted key such as detector.gate=16")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return parts, value


def apply_sets(data: dict, sets) -> dict:
    """The config tables ``data`` with each ``--set KEY=VALUE`` of ``sets`` applied.

    Keys are dotted paths of the TOML tables (``detector.gate``,
    ``ladar.noise.sigma0``, ``experiment.seed``); the result is validated by the
    config class like a file, which names an unknown table or key.  Setting
    ``detector.name`` to another detector without ``detector.gate`` drops the old
    detector's gate and parameters, as choosing another detector anywhere does; the
    same name keeps them.  A ``[ladar]`` angle set in one unit replaces the table's
    value in the other (``ladar.fov_deg=180`` replaces the resolved ``fov``), as a
    file that gives only one of them does.  ``ladar.noise=NAME`` takes a noise preset
    whole, and ``ladar.noise.model`` set to another model drops the old model's
    parameters (those set with it stay).  A key that follows from another when not
    given follows the new value of what it follows if it held the value it would follow
    with (:data:`gradedge.experiments.ladar_followers.LADAR_FOLLOWERS`: ``ladar.fov``
    moves ``angle_min``, the noise model ``beam_divergence``, that ``sub_rays``;
    ``windows.window`` a non-overlapping ``stride``), so ``--set`` on a saved, resolved
    config gives what it gives on the defaults; set the follower too to keep it.
    """
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    parsed = [parse_set(t) for t in (sets or ())]
    keys = {".".join(p) for p, _ in parsed}
    for base in LADAR_DEG_KEYS:
        if f"ladar.{base}" in keys and f"ladar.{base}_deg" in keys:
            raise ConfigError(f"--set ladar.{base} and ladar.{base}_deg: expected one of them (the same angle in "
                              f"radians and in degrees)")
    names = [v for p, v in parsed if ".".join(p) == "detector.name"]
    if names and isinstance(out.get("detector"), dict) and \
            names[-1] != out["detector"].get("name", DetectorConfig().name):
        # another detector: its own defaults, not the old one's gate and parameters
        # (the same name keeps them: --config tuned.toml --detector gradient)
        for drop in ("gate", "params"):
            if f"detector.{drop}" not in keys:
                out["detector"].pop(drop, None)
        if "detector.update" not in keys and not takes_update(names[-1]):
            out["detector"].pop("update", None)
    updates = [v for p, v in parsed if ".".join(p) == "detector.update"]
    if updates and updates[-1] != "both":
        name = names[-1] if names else (out.get("detector") or {}).get("name", DetectorConfig.name)
        if takes_update(name) is False:  # a detector without the rule (an unknown name is named later)
            raise ConfigError(f"--set detector.update={updates[-1]}: {no_update_rule(name)}")
    # a noise preset's name (noise = "tof", in the file or a --set) is its table {model = NAME}:
    # its keys can then be set like any table's
    if isinstance(out.get("ladar"), dict) and isinstance(out["ladar"].get("noise"), str):
        out["ladar"]["noise"] = {"model": out["ladar"]["noise"]}
    parsed = [(p, {"model": v}) if ".".join(p) == "ladar.noise" and isinstance(v, str) else (p, v) for p, v in parsed]
    models = [v for p, v in parsed if ".".join(p) == "ladar.noise.model"]
    noise = out.get("ladar", {}).get("noise") if isinstance(out.get("ladar"), dict) else None
    if isinstance(out.get("ladar"), dict) and any(p[0] == "ladar" for p, _ in parsed):
        chosen = [v.get("model") if ".".join(p) == "ladar.noise" else v for p, v in parsed
                  if ".".join(p) == "ladar.noise.model" or (".".join(p) == "ladar.noise" and isinstance(v, dict))]
        model_changed = bool(chosen) and isinstance(noise, dict) and chosen[-1] != noise.get("model")
        out["ladar"] = follow_again(out["ladar"], keys, model_changed)
    if isinstance(out.get("windows"), dict) and "windows.window" in keys and "windows.stride" not in keys:
        w = out["windows"]
        if "stride" in w and w.get("stride") == w.get("window"):  # non-overlapping: stays so at the new size
            out["windows"] = {k: v for k, v in w.items() if k != "stride"}
    if models and isinstance(noise, dict) and models[-1] != noise.get("model"):
        # another noise model: its own defaults, not the old model's parameters (as for a detector)
        out["ladar"] = dict(out["ladar"], noise={k: v for k, v in noise.items() if k == "model"})
    for parts, value in parsed:
        node = out
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                raise ConfigError(f"--set {'.'.join(parts)}: {'.'.join(parts[:i + 1])} is a value, not a table")
            else:
                child = node[part] = dict(child)
            node = child
        if parts[0] == "ladar" and len(parts) == 2:
            _drop_angle_twin(node, parts[-1])
        if isinstance(node.get(parts[-1]), dict) and not isinstance(value, dict):
            raise ConfigError(f"--set {'.'.join(parts)}: that is a table; set one of its keys "
                              f"({', '.join(sorted(node[parts[-1]])) or 'none'})")
        node[parts[-1]] = value
    return out


#: The ``[ladar]`` angles that may be given in degrees as ``<name>_deg``
#: (``gradedge.sim.ladar``'s list, repeated here: a run on a real log never imports the
#: simulator; a test checks that the two agree).
LADAR_DEG_KEYS = ("angle_increment", "fov", "angle_min", "elevation", "beam_divergence")


def _drop_angle_twin(ladar: dict, key: str) -> None:
    """Before ``--set ladar.<key>``: remove the same angle in the other unit from the
    ``ladar`` table, which a resolved config always holds in radians."""
    if key.endswith("_deg") and key[:-4] in LADAR_DEG_KEYS:
        ladar.pop(key[:-4], None)
    elif key in LADAR_DEG_KEYS:
        ladar.pop(f"{key}_deg", None)


def check_tables(data: dict, tables: set, source: str | None) -> None:
    """Every top-level key of a config file is one of ``tables`` and holds a table."""
    for table, body in data.items():
        if table not in tables:
            raise ConfigError(f"unknown table; expected one of {', '.join(sorted(tables))}", file=source,
                              table=table)
        if not isinstance(body, dict):
            raise ConfigError("expected a table", file=source, table=table)


def detector_with_sets(detector: DetectorConfig, sets, command: str) -> DetectorConfig:
    """``detector`` with ``--set detector.KEY=VALUE`` strings applied, for commands that
    take only a detector (``detect``, ``figures``); other tables are refused."""
    if not sets:
        return detector
    for text in sets:
        if parse_set(text)[0][0] != "detector":
            raise ConfigError(f"--set {text}: {command} takes only [detector] keys (detector.gate, "
                              f"detector.params.<name>, ...)")
    base = {"detector": detector.table()}
    body = apply_sets(base, sets)["detector"]
    known = {f.name for f in dataclasses.fields(DetectorConfig)}
    unknown = set(body) - known
    if unknown:
        first = sorted(unknown)[0]
        raise ConfigError(f"unknown key(s) {', '.join(sorted(unknown))}; expected one of {', '.join(sorted(known))} "
                          f"(a detector's own parameter goes under [detector.params]: detector.params.{first})",
                          file="--set", table="detector")
    try:
        return DetectorConfig(**body)
    except ConfigError as exc:
        raise ConfigError(str(exc), file="--set") from None


def load_config(path: str | Path | None = None, sets=(), **overrides) -> ExperimentConfig:
    """Read a TOML config (or the defaults when ``path`` is None), apply ``--set``
    strings (:func:`apply_sets`) and then the keyword overrides."""
    if path is None:
        config = ExperimentConfig()
    else:
        config = ExperimentConfig.from_dict(read_toml(path), source=str(path))
    if sets:
        before = config
        # the [ladar] table as given, not resolved, so that a set angle derives what
        # depends on it (fov -> angle_min) as in a file; its noise table resolved, so
        # that one noise key can be set alone (ladar.noise.sigma0=0.01)
        tables = config.to_dict()
        tables["ladar"] = {**config.ladar, "noise": tables["ladar"]["noise"]}
        config = ExperimentConfig.from_dict(apply_sets(tables, sets), source="--set")
        if config.scene != before.scene and config.scene_sha256 == before.scene_sha256:
            config = dataclasses.replace(config, scene_sha256=None)  # the old scene's
    try:
        config.ladar_config()
    except ConfigError as exc:
        raise ConfigError(str(exc), file=str(path) if path is not None and not sets else
                          ("--set" if sets else None)) from None
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return config.replace(**overrides) if overrides else config


def toml_value(value) -> str:
    """``value`` (bool, int, float, str or a list of them) as a TOML value; floats as
    ``repr`` (they read back the same), infinities and NaN as TOML spells them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if math.isnan(value):
            return "nan"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def dump_toml(data: dict) -> str:
    """TOML text of a dict of tables (nested tables become ``[a.b]``); stable key order."""
    lines: list[str] = []

    def table(name, body):
        scalars = {k: v for k, v in body.items() if not isinstance(v, dict)}
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {toml_value(v)}" for k, v in scalars.items())
        lines.append("")
        for k, v in body.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)

    for name, body in data.items():
        table(name, body)
    return "\n".join(lines)
