"""Self-describing results folders: ``<out>/<timestamp>_<name>/`` plus ``<out>/latest``.

Each folder holds the resolved ``config.toml``, ``metrics.json`` (deterministic: the
same config gives the same bytes), ``run.json`` (timings and versions, which vary),
``features.csv`` and the figures.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from experiments.config import dump_toml

__all__ = ["make_run_dir", "write_json", "write_run_json", "provenance", "write_repeatability", "ResultsError"]

#: The packages whose versions every run.json records.
DEPENDENCIES = ("numpy", "scipy", "pybullet", "trimesh", "matplotlib", "tqdm", "rosbags")


class ResultsError(ValueError):
    """The output folder cannot be created or written."""


def _clean(value):
    """JSON cannot hold NaN or inf: they become null; numpy scalars become Python."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist") and getattr(value, "ndim", 0) > 0:
        return _clean(value.tolist())
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data) -> None:
    path.write_text(json.dumps(_clean(data), indent=2) + "\n", encoding="utf-8")


def _git_commit() -> dict | None:
    """The checkout's commit and whether it has local changes, when run from one."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(dirty)} if commit else None


def provenance() -> dict:
    """What produced a result: command line, gradedge version and kernel, git commit
    (from a checkout), Python, platform and the dependencies' versions."""
    import platform
    import sys
    from importlib import metadata

    import gradedge

    versions = {}
    for name in DEPENDENCIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "command": list(sys.argv),
        "gradedge_version": gradedge.__version__,
        "kernel": gradedge.KERNEL,
        "git": _git_commit(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "dependencies": versions,
    }


def write_run_json(run_dir: Path, timings: dict, **extra) -> None:
    """``run.json``: :func:`provenance` and the run's timings (s); varies run to run,
    unlike ``metrics.json``."""
    write_json(Path(run_dir) / "run.json", {**provenance(), "timings_s": timings, **extra})


def make_run_dir(out: str | Path, name: str) -> Path:
    """Create ``out/<UTC timestamp>_<name>/`` and point ``out/latest`` at it."""
    out = Path(out)
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    try:
        out.mkdir(parents=True, exist_ok=True)
        run = out / f"{stamp}_{name}"
        suffix = 1
        while run.exists():
            suffix += 1
            run = out / f"{stamp}_{name}-{suffix}"
        run.mkdir()
        probe = run / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ResultsError(f"cannot write results to {out}: {exc.strerror or exc}") from None
    latest = out / "latest"
    try:
        if latest.is_symlink() or latest.exists():
            latest.unlink()
        os.symlink(run.name, latest)
    except OSError:
        pass  # a filesystem without symlinks still gets the results
    return run


def write_repeatability(result, run_dir: Path, figures: bool = True) -> dict:
    """Write a :class:`~experiments.repeatability.RepeatabilityResult` into ``run_dir``."""
    from experiments.scoring import write_features_csv

    (run_dir / "config.toml").write_text(dump_toml(result.config.to_dict()), encoding="utf-8")
    metrics = result.metrics()
    write_json(run_dir / "metrics.json", metrics)
    write_run_json(run_dir, result.timings)
    write_features_csv(run_dir / "features.csv", [result.window], result.config.radius)
    if figures:
        from experiments import plots

        plots.save_repeatability_figures(result, run_dir)
    return metrics
