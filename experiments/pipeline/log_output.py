"""What a real-data repeatability run writes: files and the terminal summary.

The figure is :func:`gradedge.experiments.viz.log_plots.save_log_figures`'s.
"""

from __future__ import annotations

import csv
from pathlib import Path

from gradedge.experiments.config import dump_toml
from gradedge.experiments.pipeline.log_run import LogRepeatabilityResult
from gradedge.experiments.scoring.metrics import COUNT_KEYS, score_metrics, summary_table, write_features_csv

__all__ = ["write_log_repeatability", "window_rows", "summary"]


def window_rows(result: LogRepeatabilityResult) -> list[dict]:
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


def write_log_repeatability(result: LogRepeatabilityResult, run_dir, figures: bool = True, figure_options=None) -> dict:
    """``config.toml``, ``metrics.json``, ``run.json``, ``features.csv``, ``windows.csv``
    and (``figures``) ``windows.png`` into ``run_dir``; returns the metrics."""
    from gradedge.experiments.results import write_json, write_run_json

    run_dir = Path(run_dir)
    (run_dir / "config.toml").write_text(dump_toml(result.config.to_dict()), encoding="utf-8")
    metrics = result.metrics()
    write_json(run_dir / "metrics.json", metrics)
    write_run_json(run_dir, result.timings)
    write_features_csv(run_dir / "features.csv", result.windows, result.experiment.radius)
    rows = window_rows(result)
    with open(run_dir / "windows.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()})
    if figures:
        from gradedge.experiments.viz.log_plots import save_log_figures

        save_log_figures(result, run_dir, figure_options)
    return metrics


def _fmt(v, digits=2):
    return "—" if v is None else f"{v:.{digits}f}"


def summary(metrics: dict) -> str:
    """The terminal table: header lines, then :func:`gradedge.experiments.scoring.metrics.summary_table`."""
    rd = metrics["read"]
    sp = metrics["features_per_scan"]
    noise = metrics["noise"]
    lines = [
        f"{metrics['source']} ({rd['format']}): {rd['scans']} scans read, {rd['no_return']} no-returns -> +inf, "
        f"{rd['skipped']} bad lines skipped" + (" (lenient)" if rd["skipped"] else "")
        + (f", poses from {rd['pose_topic']}" if rd.get("pose_topic") else "")
        + (f", {rd['dropped']} scans dropped (stamped outside the poses' time range)" if rd.get("dropped") else "")
        + (", file truncated: only the scans before the break are kept (lenient)" if rd.get("truncated") else ""),
        f"range noise: {noise['model']['description']} ({noise['source']})",
        f"detector {metrics['detector']} {metrics['detector_config']}, features on the "
        f"{metrics['features_config']['side']} side, gaps {'counted' if metrics['features_config']['gaps'] else 'ignored'}",
        f"{metrics['n_windows']} {metrics['windows_config']['rule']}"
        + (" (stopped early)" if metrics["stopped_early"] else ""),
        f"features per scan: mean {_fmt(sp['mean'], 1)}, std {_fmt(sp['std'], 1)}, min {_fmt(sp['min'], 0)}, "
        f"max {_fmt(sp['max'], 0)}; free edges per pose {[round(v, 1) for v in metrics['free_features_per_pose']]}",
        "",
        summary_table(metrics, unit="scans"),
    ]
    return "\n".join(lines)
