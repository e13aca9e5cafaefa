"""``gradedge scan``: simulate one scan to an ``.npz`` file.

Simulates one sweep of the scene's ladar (:class:`gradedge.sim.Ladar`) and saves it
(:func:`gradedge.experiments.sources.scanfile.save_scan`).
"""

from __future__ import annotations

import math

from gradedge.experiments.cli.cli_helpers import echo, set_argument

__all__ = ["add_parser", "cmd_scan"]


def _parse_pose(index, pose_deg, scene):
    """The scan pose (x m, y m, heading rad): ``--pose INDEX`` of the scene's poses,
    or ``--pose-deg X,Y,HEADING`` (heading in degrees, as in scene files), or the
    scene's first pose."""
    import math

    if pose_deg is not None:
        parts = pose_deg.split(",")
        try:
            x, y, h = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"--pose-deg must be x,y,heading_deg (m, m, degrees), got {pose_deg!r}") from None
        if not all(math.isfinite(v) for v in (x, y, h)):
            raise ValueError(f"--pose-deg must hold finite numbers, got {pose_deg!r}")
        return (x, y, math.radians(h))
    if index is None:
        return scene.poses[0]
    try:
        i = int(index)
    except ValueError:
        hint = f"; for x,y,heading in degrees use --pose-deg {index}" if "," in index else ""
        raise ValueError(f"--pose must be a pose index of the scene, got {index!r}{hint}") from None
    if not 0 <= i < len(scene.poses):
        raise ValueError(f"--pose index {i} out of range: scene {scene.name!r} has {len(scene.poses)} poses")
    return scene.poses[i]


def cmd_scan(args) -> int:
    import numpy as np

    import gradedge.scenes as scenes
    import gradedge.sim as sim
    from gradedge.experiments.config import load_config
    from gradedge.experiments.sources.scanfile import check_scan_path, save_scan

    config = load_config(args.config, args.set, scene=args.scene, seed=args.seed)
    scene = scenes.load(config.scene)
    pose = _parse_pose(args.pose, args.pose_deg, scene)
    check_scan_path(args.out, force=args.force)  # before simulating
    # a pose of the scene (by its index or its coordinates) draws the noise a run draws at
    # it (one stream per pose, the run's ``[seed, pose]``: the same scan as that run's);
    # any other pose the seed's own
    index = int(args.pose) if args.pose is not None else next(
        (i for i, p in enumerate(scene.poses) if tuple(map(float, p)) == tuple(map(float, pose))), None)
    rng = np.random.default_rng(config.seed if index is None else [config.seed, index])
    with sim.World(scene) as world:
        scan = sim.Ladar(config.ladar_config()).scan(world, pose, rng)
    path = save_scan(scan, args.out, force=args.force)
    where = f"({pose[0]:g} m, {pose[1]:g} m, {math.degrees(pose[2]):g} deg)"  # degrees, as --pose-deg takes them
    echo(f"{len(scan)} samples from pose {where} of {scene.name} -> {path}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge scan``."""
    p = subparsers.add_parser("scan", help="simulate one scan to an .npz file")
    p.add_argument("--scene", help="scene name or file")
    p.add_argument("--config", help="experiment config TOML (its [ladar] table is used)")
    set_argument(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--pose", help="pose index of the scene (default 0: the first pose)")
    where.add_argument("--pose-deg", metavar="X,Y,HEADING", help="any pose: x, y in m and heading in degrees")
    p.add_argument("--seed", type=int, help="random seed (at a pose of the scene, the scan a run with this seed "
                   "makes there)")
    p.add_argument("--out", default="scan.npz", help="output file (default scan.npz); an existing file is "
                   "refused unless --force")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.set_defaults(func=cmd_scan)
    return p
