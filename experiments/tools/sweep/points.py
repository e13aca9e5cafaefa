"""The points of a sweep and its trials: one resolved config per point and seed.

A *trial* is one parameter point at one seed; its id is the first 12 hex digits of
the SHA-1 of its resolved config's TOML text (:func:`trial_id`).
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from dataclasses import dataclass

from gradedge.experiments.config import ConfigError, dump_toml
from gradedge.experiments.tools.sweep.spec import Param, SweepError, SweepSpec, resolve_config, set_text

__all__ = ["Trial", "trial_id", "resolve_trial", "expand_trials", "check_sources"]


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
        """What the windows depend on (scene, seed, ladar or sensor, and the protocol's
        ``enabled``, ``repeats`` and ``poses_per_window``, which decide how many noise
        realisations and which poses a window holds): trials with one group share one
        simulation.  None for a log run."""
        if self.log:
            return None
        e = self.config["experiment"]
        sensor = {"sensor": self.config["sensor"]} if "sensor" in self.config else {"ladar": self.config["ladar"]}
        protocol = {k: v for k, v in (self.config.get("protocol") or {}).items()
                    if k in ("enabled", "repeats", "poses_per_window")}
        return dump_toml({"experiment": {"scene": e["scene"], "seed": e["seed"]}, **sensor, "protocol": protocol})


def trial_id(config: dict, log: bool = False) -> str:
    """12 hex digits of the SHA-1 of the resolved config's TOML text and of what its numbers
    depend on besides (:func:`source_digest`): a folder resumed after the scene file, the
    log or the protocol changed runs its trials again instead of keeping the old numbers."""
    text = dump_toml(config) + "\n" + source_digest(config, log)
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:12]


def source_digest(config: dict, log: bool) -> str:
    """The SHA-256 of the trial's scans' source (the scene file, or the log) and the
    protocol's version, as text."""
    from gradedge.experiments.pipeline.run import PROTOCOL_VERSION
    from gradedge.scenes import SceneError, scene_path

    try:
        path = str(config["log"]["path"]) if log else str(scene_path(config["experiment"]["scene"]))
        st = os.stat(path)
        digest = _file_digest(path, st.st_size, st.st_mtime_ns)
    except (OSError, SceneError):  # the trial's own run names what is missing
        digest = "unreadable"
    return f"{digest} protocol {PROTOCOL_VERSION}"


@functools.lru_cache(maxsize=64)
def _file_digest(path: str, size: int, mtime_ns: int) -> str:
    # the file's SHA-256 (pin_scene's digest of a scene), once per file as it is: a log of
    # tens of MB, or a grid's scene, is read once, not per trial
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def resolve_trial(spec: SweepSpec, point, seed: int) -> Trial:
    """The trial of ``point`` (``((key, value), ...)``) at ``seed``."""
    point = tuple(point)
    sets = [set_text(k, v) for k, v in point] + [f"experiment.seed={int(seed)}"]
    try:
        config = resolve_config(spec.base, spec.log, sets)
    except ConfigError as exc:
        raise SweepError(f"trial {', '.join(sets)}: {exc}", file=spec.source) from None
    return Trial(trial_id(config, spec.log), point, int(seed), config, spec.log)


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


def check_sources(spec: SweepSpec, trials=(), load_scene=None) -> None:
    """Refuse, before the first trial, a scene or log that no trial could read.

    The scenes are the base config's, those listed for ``experiment.scene`` (grid
    values, random or optuna choices) and those of ``trials``; each is loaded with
    ``load_scene`` (default :func:`gradedge.scenes.load`).  A log sweep's log must be a
    file.  :class:`SweepError` naming the spec file and key.
    """
    from pathlib import Path

    if spec.log:
        path = spec.base["log"].get("path")
        if path is not None and not Path(path).is_file():
            raise SweepError(f"log {path!r}: no such file" if not Path(path).exists() else
                             f"log {path!r}: not a regular file", file=spec.source, table="sweep", key="log")
        return
    if load_scene is None:
        import gradedge.scenes as scenes

        load_scene = scenes.load
    names = {}
    for p in spec.params:
        if p.key == "experiment.scene":
            names.update({c: (f"sweep.{spec.mode}", p.key) for c in p.choices or ()})
    if not names:  # the base config's scene is every trial's
        names[spec.base["experiment"]["scene"]] = ("sweep", "scene")
    for t in trials:
        names.setdefault(t.config["experiment"]["scene"], (f"sweep.{spec.mode}", "experiment.scene"))
    for name, (table, key) in names.items():
        try:
            load_scene(name)
        except (ValueError, OSError) as exc:  # SceneError, a missing mesh file
            raise SweepError(f"scene {name!r}: {' '.join(str(exc).split())}", file=spec.source, table=table,
                             key=key) from None
