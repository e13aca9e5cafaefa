"""The one writer: a run's results folder, whatever its source.

:func:`write_result` writes an :class:`~gradedge.experiments.pipeline.experiment.ExperimentResult`
into a folder (a :class:`gradedge.experiments.results.RunDir`'s):

* ``config.toml`` — the run's :class:`~gradedge.experiments.run_config.RunConfig`, one schema;
* ``metrics.json`` — :meth:`ExperimentResult.metrics` (no timings: same config, same bytes);
* ``run.json`` — provenance and timings;
* tables: ``features.csv`` (scene and log runs: every feature, its group and truth),
  ``windows.csv`` (log runs: the counts per window), ``summary.txt`` (3-D runs: the
  console table);
* figures, drawn from the finished result: a scene run's four (Figs. 7, 11, 12, the
  truth curve; in the workers of a :class:`gradedge.experiments.viz.figure_jobs.RepeatabilityFigures`
  when given one), a log run's ``windows.png``, a 3-D run's ``repeatability3d.png``.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

from gradedge.experiments import results
from gradedge.experiments.config import dump_toml
from gradedge.experiments.scoring import metrics as scoring
from gradedge.experiments.scoring.metrics import COUNT_KEYS, score_metrics

__all__ = ["write_result", "window_rows"]


def write_result(result, run_dir, figures: bool = True, figure_options=None, figure_jobs=None) -> dict:
    """Write ``result`` into ``run_dir`` (module docstring); returns its metrics.

    ``figure_options`` (:class:`gradedge.experiments.viz.figure_output.FigureOptions`) sets
    the figures' format and dpi; ``figure_jobs`` (a scene run's
    :class:`~gradedge.experiments.viz.figure_jobs.RepeatabilityFigures` writing into
    ``run_dir`` with those options) draws its figures in worker processes while the
    files are written."""
    run_dir = Path(run_dir)
    paper, kind = result.paper, result.kind
    if figures and figure_jobs is not None and kind == "scene":
        figure_jobs.submit_rest(paper)  # its workers draw while the files below are written
    (run_dir / "config.toml").write_text(dump_toml(result.run_config.to_dict()), encoding="utf-8")
    metrics = result.metrics()
    results.write_json(run_dir / "metrics.json", metrics)
    if kind == "scene":
        scoring.write_features_csv(run_dir / "features.csv", [paper.window], paper.config.radius)
    elif kind == "log":
        scoring.write_features_csv(run_dir / "features.csv", paper.windows, paper.experiment.radius)
        _write_windows_csv(run_dir / "windows.csv", window_rows(paper))
    else:
        from gradedge.experiments.pipeline.summaries import three_d_summary

        (run_dir / "summary.txt").write_text(three_d_summary(metrics) + "\n", encoding="utf-8")
    t = time.perf_counter()
    if figures:
        _figures(result, run_dir, figure_options, figure_jobs)
    timings = {**paper.timings, **result.timings}
    if figures:
        timings["figures_s"] = time.perf_counter() - t
    results.write_run_json(run_dir, timings)
    return metrics


def _figures(result, run_dir: Path, options, jobs) -> None:
    paper = result.paper
    if result.kind == "scene":
        if jobs is not None:
            jobs.finish(paper)
        else:
            from gradedge.experiments.viz import plots

            plots.save_repeatability_figures(paper, run_dir, options)
    elif result.kind == "log":
        from gradedge.experiments.viz.log_plots import save_log_figures

        save_log_figures(paper, run_dir, options)
    else:
        from gradedge.experiments.viz.three_d_plots import save_figure

        save_figure(paper, run_dir / "repeatability3d.png", options)


def _write_windows_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()})


def window_rows(result) -> list[dict]:
    """Per window and radius: the counts (the rows of ``windows.csv``)."""
    out = []
    for w in result.windows:
        m = score_metrics([w], result.experiment.radius)
        for row in m["by_radius"]:
            out.append({"window": w.index, "radius_m": row["radius_m"],
                        "scans": " ".join(str(s.scan_id) for s in w.scans),
                        "travel_start_m": result.travel[w.scans[0].scan_id],
                        "travel_end_m": result.travel[w.scans[-1].scan_id],
                        "features": " ".join(str(len(s.features)) for s in w.scans),
                        **{k: row[k] for k in COUNT_KEYS}})
    return out
