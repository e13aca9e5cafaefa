"""``gradedge repeatability3d``: the repeatability experiment with a multi-beam 3-D ladar.

Runs :func:`gradedge.experiments.pipeline.three_d_run.run_repeatability3d` and writes
its results (:func:`~gradedge.experiments.pipeline.three_d_run.write_result`).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from gradedge.experiments.pipeline.three_d_run import LEVEL_SENSORS, ThreeDConfig
from gradedge.experiments.cli.cli_helpers import echo

__all__ = ["add_parser", "cmd_repeatability3d"]


def add_parser(subparsers):
    """Register ``gradedge repeatability3d``."""
    p = subparsers.add_parser("repeatability3d", help="the repeatability experiment with a multi-beam 3-D ladar")
    # the fields' defaults, without ThreeDConfig()'s check (it imports the simulator)
    d = argparse.Namespace(**{f.name: f.default for f in dataclasses.fields(ThreeDConfig)})
    p.add_argument("--scene", default=d.scene, help=f"scene name or file (default {d.scene})")
    p.add_argument("--sensor", default=d.sensor, help=f"sensor preset, one of {', '.join(LEVEL_SENSORS)} "
                   f"(default {d.sensor})")
    p.add_argument("--sensor-height", type=float, default=d.sensor_height, help="m above z = 0 (default 1.8)")
    p.add_argument("--detector", default=d.detector, help="a name in gradedge list detectors (default gradient)")
    p.add_argument("--gate", type=float, help="the detector's gate (default: its own)")
    p.add_argument("--radius", type=float, default=d.radius, help="headline radius in m (default 1.0)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--draws", type=int, default=d.draws, help="chance draws (default 200)")
    p.add_argument("--backend", default=d.backend, help="ray casting: pybullet (default) or embree")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--no-figures", action="store_true")
    p.set_defaults(func=cmd_repeatability3d)
    return p


def cmd_repeatability3d(args) -> int:
    from gradedge.experiments.pipeline.three_d_run import run_repeatability3d, summary, write_result
    from gradedge.experiments.results import RunDir

    config = ThreeDConfig(scene=args.scene, sensor=args.sensor, sensor_height=args.sensor_height,
                          detector=args.detector, gate=args.gate, radius=args.radius, seed=args.seed,
                          draws=args.draws, backend=args.backend)
    with RunDir(args.out, f"{Path(config.scene).stem}_{config.sensor}_{config.detector}_3d") as run:
        result = run_repeatability3d(config)
        metrics = write_result(result, run.path, figures=not args.no_figures)
    echo(summary(metrics))
    echo(f"\nresults: {run.final}")
    return 0
