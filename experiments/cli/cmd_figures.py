"""``gradedge figures``: the paper's Figs. 3-12 reproduced from the simulator, into a results folder.

Calls :func:`gradedge.experiments.viz.figures_run.make_figures`; the figures are described in
:mod:`gradedge.experiments.viz.figures`.
"""

from __future__ import annotations

import sys

from gradedge.experiments.cli.cli_helpers import echo, named_by_flag

__all__ = ["add_parser", "cmd_figures"]


def cmd_figures(args) -> int:
    """``gradedge figures``: write the figures into a results folder, complete or absent."""
    import dataclasses
    import time

    from gradedge.experiments.config import ConfigError, DetectorConfig, detector_with_sets, dump_toml
    from gradedge.experiments.viz.figure_output import figure_options
    from gradedge.experiments.results import RunDir, write_run_json

    from gradedge.experiments.viz.figures import FIGURES, PAPER_GATE
    from gradedge.experiments.viz.figures_run import FiguresConfig, load_figures_config, make_figures

    config = load_figures_config(args.config, args.set)
    if args.detector is not None:
        # the paper's gate 9 is a χ² gate: it stays for the gradient family, any other
        # detector brings its own default; --set detector.* still applies on top
        try:
            detector = DetectorConfig(name=args.detector)
        except ConfigError as exc:  # the flag's value, named by the flag
            raise named_by_flag(exc, [("[detector]: name: ", "--detector")]) from None
        if detector.takes_update:
            detector = DetectorConfig(name=args.detector, gate=PAPER_GATE)
        detector = detector_with_sets(detector, [s for s in args.set if s.split("=", 1)[0].startswith("detector.")],
                                      "figures")
        config = dataclasses.replace(config, detector=detector)
    try:
        config = dataclasses.replace(config, seed=config.seed if args.seed is None else args.seed,
                                     output=figure_options(args, config.output))
        config = FiguresConfig(seed=config.seed, detector=config.detector, output=config.output)  # checks --seed
    except ConfigError as exc:
        raise named_by_flag(exc, [("[figures]: seed: ", "--seed")] if args.seed is not None else []) from None
    with RunDir(args.out, "figures", kind="figures") as run:
        bar = None
        step = None
        if not args.quiet:
            from tqdm import tqdm

            bar = tqdm(total=2 * len(FIGURES), desc="figures", unit="step", file=sys.stderr, leave=False)
            step = bar.update
        t0 = time.perf_counter()
        try:
            paths = make_figures(run.path, config=config, progress=step)
        finally:
            if bar is not None:
                bar.close()
        write_run_json(run.path, {"total_s": time.perf_counter() - t0}, seed=config.seed)
        (run.path / "config.toml").write_text(dump_toml(config.to_dict()), encoding="utf-8")
    n = sum(p.suffix == config.output.suffix for p in paths)
    echo(f"{n} figures (Figs. {FIGURES[0].number}-{FIGURES[-1].number}, {config.output.format}) with captions.md "
          f"-> {run.final}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge figures [--config FILE] [--set KEY=VALUE] [--out results/] [--seed N]
    [--format png|pdf|svg] [--dpi N] [--caption-in-figure] [--quiet]``."""
    from gradedge.experiments.viz.figure_output import add_figure_arguments

    p = subparsers.add_parser("figures", help="reproduce the paper's Figs. 3-12 from the simulator")
    p.add_argument("--config", help="figures config TOML: [figures] seed, format, dpi, caption_in_figure and "
                   "[detector] (a figures run's config.toml is one)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set one key of the figures config (repeatable), after --config, before the other flags: "
                        "--set detector.gate=16 --set figures.dpi=600 (default detector: the gradient filter at "
                        "the paper's gate 9)")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--seed", type=int, default=None, help="random seed of the noisy scans (default 0)")
    add_figure_arguments(p, caption=True)
    p.add_argument("--detector", help="the detector whose features and traces are drawn (default gradient at the "
                   "paper's gate 9; another detector at its own default gate), or module:Class (docs/plugins.md); "
                   "replaces the config's [detector], then --set detector.* applies")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_figures)
    return p
