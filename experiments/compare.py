"""``gradedge compare``: every detector on the same scans, scored the same way.

One row per detector: features per scan, groups found from all poses and from at
least two (at the config's radius) with their ratio to the chance level of the same
density, precision and recall against the simulator's true discontinuities, and the
detection time per scan (``detect_scan`` alone, in the run that produced the row).  Written as Markdown, CSV and a bar chart.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

__all__ = ["CompareResult", "compare_scene", "compare_log", "write_compare"]

COLUMNS = ("detector", "features_per_scan", "repeated_all", "chance_all", "ratio_all", "repeated_at_least_two",
           "chance_at_least_two", "ratio_at_least_two", "precision", "recall", "ms_per_scan")


@dataclass
class CompareResult:
    source: str
    radius: float
    n_poses: int
    rows: list  # dicts keyed by COLUMNS

    def markdown(self) -> str:
        head = (f"| detector | features/scan | all {self.n_poses} poses (chance, ratio) | ≥ 2 poses (chance, ratio) "
                f"| precision | recall | ms/scan |")
        lines = [head, "|---|---:|---:|---:|---:|---:|---:|"]

        def f(v, d=2):
            return "—" if v is None else f"{v:.{d}f}"

        def count(v):  # an int for one run, a mean over windows for a log
            return str(v) if isinstance(v, int) else f"{v:.2f}"

        for r in self.rows:
            lines.append(f"| {r['detector']} | {r['features_per_scan']:.1f} | {count(r['repeated_all'])} "
                         f"({f(r['chance_all'])}, {f(r['ratio_all'], 1)}) | {count(r['repeated_at_least_two'])} "
                         f"({f(r['chance_at_least_two'], 1)}, {f(r['ratio_at_least_two'])}) | {f(r['precision'])} "
                         f"| {f(r['recall'])} | {f(r['ms_per_scan'], 1)} |")
        return "\n".join(lines)


def compare_scene(config, detectors, progress=None) -> CompareResult:
    """Run the repeatability experiment of ``config`` once per detector name, on one
    set of simulated scans."""
    import scenes
    from gradedge import DETECTORS
    from experiments.repeatability import run_repeatability, simulate_scans

    unknown = [d for d in detectors if d not in DETECTORS]
    if unknown:
        raise ValueError(f"unknown detector(s) {', '.join(unknown)}; known detectors: {', '.join(sorted(DETECTORS))}")
    scene = scenes.load(config.scene)
    scans = simulate_scans(scene, config.ladar_config(), config.seed)
    rows = []
    for name in detectors:
        cfg = config.replace(detector={"name": name})
        result = run_repeatability(cfg, scene=scene, scans=scans)
        m = result.metrics()
        rows.append({
            "detector": name,
            "features_per_scan": sum(m["features_per_pose"]) / len(scans),
            "repeated_all": m["repeated_all"], "chance_all": m["chance_repeated_all"], "ratio_all": m["ratio_all"],
            "repeated_at_least_two": m["repeated_at_least_two"], "chance_at_least_two": m["chance_repeated_at_least_two"],
            "ratio_at_least_two": m["ratio_at_least_two"],
            "precision": m["truth"]["precision"], "recall": m["truth"]["recall"],
            "ms_per_scan": 1000.0 * result.timings["detect_s"] / len(scans),
        })
        if progress is not None:
            progress(1)
    return CompareResult(scene.name, config.radius, len(scene.poses), rows)


def compare_log(path, run_config, detectors, progress=None) -> CompareResult:
    """The same table on a real log: the windows of :func:`experiments.real.run_log_repeatability`
    per detector (counts are means over windows); no truth, so precision and recall are None.

    ``run_config`` is an :class:`experiments.real.LogRunConfig` (read options, windows).
    """
    from gradedge import DETECTORS
    from experiments.real import run_log_repeatability

    unknown = [d for d in detectors if d not in DETECTORS]
    if unknown:
        raise ValueError(f"unknown detector(s) {', '.join(unknown)}; known detectors: {', '.join(sorted(DETECTORS))}")
    rows = []
    n_poses = run_config.windows.window
    for name in detectors:
        run = run_config.replace(experiment={"detector": {"name": name}})
        result = run_log_repeatability(path, run, variants=False)
        m = result.metrics()
        n_scans = sum(len(w.scans) for w in result.windows) or 1
        rows.append({
            "detector": name,
            "features_per_scan": m["features_per_scan"]["mean"],
            "repeated_all": m["repeated_all"], "chance_all": m["chance_repeated_all"], "ratio_all": m["ratio_all"],
            "repeated_at_least_two": m["repeated_at_least_two"], "chance_at_least_two": m["chance_repeated_at_least_two"],
            "ratio_at_least_two": m["ratio_at_least_two"],
            "precision": None, "recall": None,
            "ms_per_scan": 1000.0 * result.timings.get("detect_s", float("nan")) / n_scans,
        })
        if progress is not None:
            progress(1)
    return CompareResult(Path(path).name, run_config.experiment.radius, n_poses, rows)


def write_compare(result: CompareResult, run_dir: Path) -> list[Path]:
    """``compare.md``, ``compare.csv`` and ``compare.png`` in ``run_dir``."""
    from experiments.plots import new_figure

    run_dir = Path(run_dir)
    md = run_dir / "compare.md"
    md.write_text(f"# {result.source}: detectors compared (radius {result.radius:g} m)\n\n{result.markdown()}\n",
                  encoding="utf-8")
    path_csv = run_dir / "compare.csv"
    with open(path_csv, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in result.rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in COLUMNS})
    fig, ax = new_figure(figsize=(9, 4))
    import numpy as np

    x = np.arange(len(result.rows))
    ax.bar(x - 0.2, [r["repeated_all"] for r in result.rows], 0.4, label=f"found from all {result.n_poses} poses")
    ax.bar(x + 0.2, [r["chance_all"] for r in result.rows], 0.4, label="chance, same density")
    ax.set_xticks(x, [r["detector"] for r in result.rows], rotation=20)
    ax.set_ylabel(f"groups within {result.radius:g} m")
    ax.set_title(f"{result.source}: repeatability against chance")
    ax.legend(fontsize=8)
    png = run_dir / "compare.png"
    fig.savefig(png, dpi=130, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return [md, path_csv, png]
