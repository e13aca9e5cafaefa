"""``gradedge repeatability3d``: ``gradedge repeatability`` with a multi-beam sensor.

The same command, flags and results as :mod:`gradedge.experiments.cli.cmd_repeatability`,
with a sensor (``--sensor``, default ``vlp16``) and the scene ``outdoor_3d`` by default.
"""

from __future__ import annotations

from gradedge.experiments.cli.cmd_repeatability import add_run_arguments, cmd_repeatability
from gradedge.experiments.run_config import LEVEL_SENSORS

__all__ = ["add_parser", "cmd_repeatability3d", "DEFAULT_SCENE", "DEFAULT_SENSOR"]

DEFAULT_SCENE = "outdoor_3d"
DEFAULT_SENSOR = "vlp16"


def cmd_repeatability3d(args) -> int:
    if args.log is not None:
        raise ValueError("repeatability3d simulates a multi-beam sensor; a log is run by gradedge repeatability --log")
    return cmd_repeatability(args, default_scene=DEFAULT_SCENE, default_sensor=DEFAULT_SENSOR)


def add_parser(subparsers):
    """Register ``gradedge repeatability3d``."""
    p = subparsers.add_parser("repeatability3d", help="the repeatability experiment with a multi-beam 3-D ladar "
                              "(repeatability --sensor vlp16 --scene outdoor_3d)")
    add_run_arguments(p, scene_help=f"scene name or file (default {DEFAULT_SCENE})",
                      sensor_help=f"sensor preset, one of {', '.join(LEVEL_SENSORS)} (default {DEFAULT_SENSOR})")
    p.add_argument("--gate", type=float, help="the detector's gate (default: its own; same as --set detector.gate=G)")
    p.add_argument("--draws", type=int, help="chance draws (default 200; sets experiment.chance_draws)")
    p.set_defaults(func=cmd_repeatability3d)
    return p
