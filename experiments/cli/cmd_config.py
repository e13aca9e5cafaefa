"""``gradedge config``: configuration utilities: ``config dump`` prints the full default config as TOML."""

from __future__ import annotations

import sys

__all__ = ["add_parser", "cmd_config_dump"]


def cmd_config_dump(args) -> int:
    """The default run's config (the default scene's), every table a run's ``config.toml``
    holds, the protocol's included: what ``--config`` reads back."""
    from gradedge.experiments.config import dump_toml
    from gradedge.experiments.run_config import load_run_config

    sys.stdout.write(dump_toml(load_run_config().to_dict()))
    return 0


def add_parser(subparsers):
    """Register ``gradedge config dump``."""
    p = subparsers.add_parser("config", help="configuration utilities")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    csub.required = True
    d = csub.add_parser("dump", help="print the full default config as TOML")
    d.set_defaults(func=cmd_config_dump, prints_data=True)  # -q keeps it: the TOML is what it is for
    return p
