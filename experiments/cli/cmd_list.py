"""``gradedge list``: the detectors or the shipped scenes, one a line."""

from __future__ import annotations

from gradedge.experiments.cli.cli_helpers import echo

__all__ = ["add_parser", "cmd_list"]


def cmd_list(args) -> int:
    """``gradedge list detectors|scenes``: the names a config or flag takes, one a line,
    with the first line of each one's description."""
    if args.what == "detectors":
        import gradedge as ge

        # plugins are listed from their entry points, not imported: a broken one still shows
        for name, origin in ge.available_detectors():
            if origin == "built-in":
                spec = ge.resolve_detector(name)
                kinds = ",".join(spec.kinds) or "-"
                echo(f"{name:12s} {kinds:18s} built-in  {spec.summary()}")
            else:
                echo(f"{name:12s} {'?':18s} {origin}")
    else:
        import gradedge.scenes as scenes

        for name in scenes.available():
            scene = scenes.load(name)
            echo(f"{name:14s} {len(scene.poses)} poses, {len(scene.objects)} objects  {scene.description}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge list detectors|scenes``."""
    p = subparsers.add_parser("list", help="list the detectors or the shipped scenes")
    p.add_argument("what", choices=["detectors", "scenes"])
    p.set_defaults(func=cmd_list, prints_data=True)  # -q keeps it: the names are what it is for
    return p
