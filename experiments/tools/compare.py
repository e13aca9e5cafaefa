"""``gradedge compare``: every detector on the same scans, scored the same way.

One row per detector, the ``null`` control first: the per-feature protocol's headline
(κ at ε 0.2 m and 20 features a scan, with its 95 % interval, the rate and its chance;
:mod:`gradedge.experiments.scoring.protocol`), the own features per scan and their truth
(precision, recall, recall of jumps and of creases); then the paper's count — the gain
over the free edges of the groups found from all poses at the config's radius, with
its chance level and ratio — the plain counts, precision and recall of every feature
against the simulator's truth, and the detection time per scan.  Between every two
detectors, κ's paired difference on the same windows with its interval
(``paired.csv``).  Written as Markdown, CSV and a bar chart.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gradedge.experiments.cpus import check_local_processes, usable_cpus

__all__ = ["CompareResult", "compare_scene", "compare_log", "scene_row", "write_compare", "split_detector_sets",
           "check_detectors", "detector_configs", "paired_rows", "COLUMNS", "PAIRED_COLUMNS"]

COLUMNS = ("detector", "kappa", "kappa_ci95_low", "kappa_ci95_high", "rate", "chance", "p_value",
           "own_features_per_scan", "own_precision", "own_recall", "own_recall_jump", "own_recall_crease",
           "features_per_scan", "gain_all", "chance_gain_all", "chance_gain_all_lo", "chance_gain_all_hi",
           "ratio_gain_all", "ratio_gain_all_gt", "repeated_all", "null_repeated_all", "chance_all", "ratio_all",
           "precision", "recall", "ms_per_scan")
#: Columns of ``paired.csv``: κ(a) − κ(b) on the same windows (a paired bootstrap).
PAIRED_COLUMNS = ("detector_a", "detector_b", "kappa_diff", "ci95_low", "ci95_high", "p_value", "windows")
#: The seed stream of the paired bootstraps: ``[seed, PAIRED_STREAM]``.
PAIRED_STREAM = 5000

#: The control every comparison shows (:class:`gradedge.NullDetector`): what the scans give away.
CONTROL = "null"


def _row(name: str, m: dict, ms_per_scan: float) -> dict:
    """One table row from a run's ``metrics.json`` (any source: the same keys); the
    protocol's columns empty (None) when it was not scored."""
    truth = m.get("truth") or {}
    own = truth.get("own") or {}
    by = own.get("by_truth_class") or {}
    h = (m.get("repeatability") or {}).get("headline") or {}
    ci = h.get("kappa_ci95") or (None, None)
    lo, hi = m["chance_gain_all_ci95"]
    return {
        "detector": name,
        "kappa": h.get("kappa"), "kappa_ci95_low": ci[0], "kappa_ci95_high": ci[1], "rate": h.get("rate"),
        "chance": h.get("chance"), "p_value": h.get("p_value"),
        "own_features_per_scan": (m.get("repeatability") or {}).get("own_features_per_scan"),
        "own_precision": own.get("precision"), "own_recall": own.get("recall"),
        "own_recall_jump": (by.get("jump") or {}).get("recall"), "own_recall_crease": (by.get("crease") or {}).get("recall"),
        "features_per_scan": float(np.mean(m["features_per_pose"])),
        "gain_all": m["gain_all"], "chance_gain_all": m["chance_gain_all"], "chance_gain_all_lo": lo,
        "chance_gain_all_hi": hi, "ratio_gain_all": m["ratio_gain_all"], "ratio_gain_all_gt": m["ratio_gain_all_gt"],
        "repeated_all": m["repeated_all"], "null_repeated_all": m["null_repeated_all"],
        "chance_all": m["chance_repeated_all"], "ratio_all": m["ratio_all"],
        "precision": truth.get("precision"), "recall": truth.get("recall"),
        "ms_per_scan": ms_per_scan,
    }


def paired_rows(names: list, scores: dict, seed: int, bootstrap: int | None = None) -> list[dict]:
    """κ(a) − κ(b) at the headline cell for every pair of compared detectors with a
    protocol score (``scores``: name -> :class:`gradedge.experiments.scoring.protocol.ProtocolScore`),
    in the table's order, ``null`` left out (it has no score), each pair's bootstrap
    from ``[seed, PAIRED_STREAM, crc32(a), crc32(b)]`` — by the two detectors' names, so a
    pair's interval does not depend on which others are compared
    (:func:`gradedge.experiments.scoring.protocol.paired_difference`)."""
    import zlib

    from gradedge.experiments.scoring.protocol import BOOTSTRAP, paired_difference

    have = [n for n in names if scores.get(n) is not None and n != CONTROL]
    out = []
    for i, a in enumerate(have):
        for j in range(i + 1, len(have)):
            b = have[j]
            d = paired_difference(scores[a], scores[b], seed=(seed, PAIRED_STREAM, zlib.crc32(a.encode("utf-8")),
                                                              zlib.crc32(b.encode("utf-8"))),
                                  bootstrap=BOOTSTRAP if bootstrap is None else bootstrap)
            out.append({"detector_a": a, "detector_b": b, **{k: d.get(k) for k in PAIRED_COLUMNS[2:]}})
    return out


def _with_control(detectors) -> list[str]:
    from gradedge import GradedgeError, UnknownDetectorError, available_detectors, resolve_detector

    detectors = list(detectors)
    known = ", ".join(sorted({name for name, _ in available_detectors()}))
    if not detectors:
        raise GradedgeError(f"no detectors to compare; known detectors: {known}")
    twice = sorted({d for d in detectors if detectors.count(d) > 1})
    if twice:
        raise GradedgeError(f"detector(s) {', '.join(twice)} named more than once; expected each detector once "
                            f"(one row each)")
    unknown = []
    for d in detectors:
        try:
            resolve_detector(d)  # a plugin that fails to load fails here, before any scan is simulated
        except UnknownDetectorError:
            unknown.append(d)
    if unknown:
        raise GradedgeError(f"unknown detector(s) {', '.join(unknown)}; known detectors: {known} "
                            f"(or module:Class for a detector of one's own)")
    return [CONTROL] + [d for d in detectors if d != CONTROL]



def split_detector_sets(detectors, sets) -> tuple[list[str], dict]:
    """The ``--set KEY=VALUE`` strings of ``compare`` as (the sets of the shared run
    config, {detector name: its ``detector.KEY=VALUE`` sets}).

    The rule: a key that starts with a compared detector's name sets that detector's
    table (``gradient.gate=3``, ``planar.params.X=1``, ``mymod:Cls.gate=2``, and
    ``null.*`` for the control); a bare ``detector.KEY`` applies to the one detector
    when ``detectors`` names one, and is refused when it names several (which one
    would it be?); ``detector.name`` is refused (the names come from ``--detectors``).
    Every other key (``experiment.*``, ``ladar.*``, ``log.*``, ...) is shared.
    """
    from gradedge.experiments.config import ConfigError

    named = [d for d in detectors if d != CONTROL] or list(detectors)
    prefixes = sorted(set(detectors) | {CONTROL}, key=len, reverse=True)  # "a.b:C" before "a"
    shared, own = [], {}
    for text in sets or ():
        key, sep, value = str(text).partition("=")
        key = key.strip()
        name = next((d for d in prefixes if key.startswith(f"{d}.")), None)
        rest = key[len(name) + 1:] if name is not None else key.removeprefix("detector.")
        if name is None and key.startswith("detector."):
            if len(named) > 1:
                raise ConfigError(f"--set {key}: compare runs {len(named)} detectors ({', '.join(named)}); set a key "
                                  f"of one of them by its name, e.g. --set {named[0]}.{rest}=VALUE")
            name = named[0]
        if name is None:
            shared.append(text)
            continue
        if rest == "name" or not sep:
            raise ConfigError(f"--set {key}: expected {name}.KEY=VALUE with a key of the [detector] table (gate, "
                              f"update, params.<name>); the detectors come from --detectors")
        own.setdefault(name, []).append(f"detector.{rest}={value}")
    return shared, own


def check_detectors(base, detectors, detector_sets=None) -> None:
    """Refuse, before any folder or scan is made, what :func:`compare_scene` and
    :func:`compare_log` would refuse of ``detectors`` and their sets: an unknown or doubled
    name, a plugin that fails to load, a set a detector does not take."""
    detector_configs(base, _with_control(detectors), detector_sets)


def detector_configs(base, detectors, detector_sets=None) -> dict:
    """{name: :class:`~gradedge.experiments.config.DetectorConfig`} of each compared
    detector: ``base``'s detector table when it is the same detector (a tuned gate from
    ``--config`` is kept), that detector's defaults otherwise, then its own sets of
    :func:`split_detector_sets`.  Built (and so checked) before any scan is made.
    ``base`` is an :class:`~gradedge.experiments.config.ExperimentConfig`."""
    from gradedge.experiments.config import ConfigError, detector_with_sets

    out = {}
    for name in detectors:
        detector = base.replace(detector={"name": name}).detector
        sets = (detector_sets or {}).get(name)
        if sets:
            try:
                detector = detector_with_sets(detector, sets, "compare")
            except ConfigError as exc:
                raise ConfigError(f"--set {name}.*: {str(exc).removeprefix('--set: ')}") from None
        out[name] = detector
    return out


@dataclass
class CompareResult:
    source: str
    radius: float
    n_poses: int
    rows: list  # dicts keyed by COLUMNS
    detectors: dict | None = None  # {name: the keyword arguments its detector ran with}
    paired: list = field(default_factory=list)  # dicts keyed by PAIRED_COLUMNS

    def markdown(self) -> str:
        from gradedge.experiments.scoring.metrics import format_p, format_ratio

        head = (f"| detector | κ [95 %] (ε 0.2 m, 20 a scan) | rate (chance) | own/scan | own truth P / R "
                f"(jump, crease) | gain, all {self.n_poses} at {self.radius:g} m (chance, ratio) | precision | recall "
                f"| ms/scan |")
        lines = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]

        def f(v, d=2):
            return "—" if v is None else f"{v:.{d}f}"

        def count(v):  # an int for one run, a mean over windows for a log
            return str(v) if isinstance(v, int) else f"{v:.2f}"

        for r in self.rows:
            if r["kappa"] is None:
                k = "no features" if r["rate"] is None and r["own_features_per_scan"] is not None else "—"
            else:
                k = f"{r['kappa']:.3f} [{f(r['kappa_ci95_low'], 3)}, {f(r['kappa_ci95_high'], 3)}]"
            lines.append(
                f"| {r['detector']} | {k} | {f(r['rate'])} ({f(r['chance'])}) | {f(r['own_features_per_scan'], 1)} "
                f"| {f(r['own_precision'])} / {f(r['own_recall'])} ({f(r['own_recall_jump'])}, "
                f"{f(r['own_recall_crease'])}) | {count(r['gain_all'])} ({f(r['chance_gain_all'])}, "
                f"{format_ratio(r, 'ratio_gain_all')}) | {f(r['precision'])} | {f(r['recall'])} "
                f"| {f(r['ms_per_scan'], 1)} |")
        if self.paired:
            lines += ["", "| κ(a) − κ(b) | difference [95 %] | p |", "|---|---:|---:|"]
            for p in self.paired:
                d = "—" if p["kappa_diff"] is None else \
                    f"{p['kappa_diff']:+.3f} [{f(p['ci95_low'], 3)}, {f(p['ci95_high'], 3)}]"
                lines.append(f"| {p['detector_a']} − {p['detector_b']} | {d} | {format_p(p['p_value'])} |")
        return "\n".join(lines)


def compare_scene(config, detectors, progress=None, detector_sets=None, client=None) -> CompareResult:
    """Run the repeatability experiment of ``config`` (a
    :class:`~gradedge.experiments.run_config.RunConfig` of a scene, 2-D or 3-D) once per
    detector name, on one set of simulated scans; the ``null`` control is always the first row.
    ``detector_sets``: {name: ``detector.KEY=VALUE`` strings} of that detector alone
    (:func:`split_detector_sets`, :func:`detector_configs`).

    ``client``: a Dask client whose workers run the detectors (:func:`scene_row`, one
    task each): the scans are simulated here once and scattered to the cluster once,
    each worker fetching them once for all its tasks (a task per detector carrying
    them would send them again with each).  Each run is deterministic, so the table
    is the same however many workers run it."""
    import gradedge.scenes as scenes
    from gradedge.experiments.pipeline.experiment import shared_windows

    from gradedge.experiments.run_config import RunConfig

    detectors = _with_control(detectors)
    config = (config if isinstance(config, RunConfig) else RunConfig(config)).pinned()
    configs = detector_configs(config.experiment, detectors, detector_sets)
    scene = scenes.load(config.experiment.scene)
    shared = shared_windows(config, scene=scene)
    if client is None:
        rows = {}
        for name in detectors:
            rows[name] = scene_row(config, name, configs[name], shared, scene)
            if progress is not None:
                progress(1)
    else:
        [data] = client.scatter([shared], hash=False)
        try:
            rows = _on_cluster(client, {name: (scene_row, config, name, configs[name], data) for name in detectors},
                               progress)
        finally:
            data.release()
    return CompareResult(scene.name, config.experiment.radius, len(scene.poses), [rows[d][0] for d in detectors],
                         {name: configs[name].kwargs() for name in detectors},
                         paired_rows(detectors, {d: rows[d][1] for d in detectors}, config.experiment.seed,
                                     config.protocol.bootstrap))


def scene_row(config, name: str, detector, shared, scene=None) -> tuple:
    """``(row, protocol score)`` of one detector (``detector`` its
    :class:`~gradedge.experiments.config.DetectorConfig`) on a scene's shared windows
    (:func:`~gradedge.experiments.pipeline.experiment.shared_windows`); ``scene`` None:
    the one the windows' frames carry (a top-level function: it runs on a Dask worker)."""
    from gradedge.experiments.pipeline.experiment import run_experiment

    scene = shared[0][0].frames[0].scene if scene is None else scene
    result = run_experiment(config.replace(experiment={"detector": detector}), shared=shared, scene=scene)
    row = _row(name, result.metrics(), 1000.0 * result.paper.timings["detect_s"] / len(scene.poses))
    return row, None if result.protocol is None else result.protocol.score


def _on_cluster(client, tasks: dict, progress) -> dict:
    """``{name: result}`` of ``tasks`` (``{name: (function, *args)}``) run on ``client``'s
    cluster, ``progress(1)`` as each finishes."""
    from distributed import as_completed

    futures = {client.submit(*task, pure=False): name for name, task in tasks.items()}
    out = {}
    try:
        for fut in as_completed(list(futures)):
            out[futures[fut]] = fut.result()
            if progress is not None:
                progress(1)
    finally:
        for fut in futures:
            fut.release()
    return out


def _log_row(run_config, name, detector):
    """One detector's row on a log (a top-level function: it runs in a worker process);
    ``detector`` its :class:`~gradedge.experiments.config.DetectorConfig`."""
    from gradedge.experiments.pipeline.experiment import run_experiment

    result = run_experiment(run_config.replace(experiment={"detector": detector}))
    n_scans = sum(len(w.scans) for w in result.paper.windows) or 1
    score = None if result.protocol is None else result.protocol.score
    return _row(name, result.metrics(), 1000.0 * result.paper.timings.get("detect_s", float("nan")) / n_scans), score


def compare_log(run_config, detectors, progress=None, workers: int | None = None,
                detector_sets=None, client=None) -> CompareResult:
    """The same table on a real log (``run_config`` a log's
    :class:`~gradedge.experiments.run_config.RunConfig`: path, read options, windows), per
    detector (counts are means over windows); no truth, so precision and recall are None.

    An ``auto`` range noise is estimated once for all detectors.  The detectors run in
    ``workers`` processes (default: one per core, at most one per detector; 1 runs
    them here, one after another); each run is deterministic, so the table does not
    depend on how many.  ``detector_sets`` as for :func:`compare_scene`.  ``client``: a
    Dask client whose workers run them instead (``workers`` unused), each reading the
    log itself: at the same path on every worker (a shared folder on a cluster of
    several machines).
    """
    import dataclasses

    detectors = _with_control(detectors)
    configs = detector_configs(run_config.experiment, detectors, detector_sets)
    read, _ = run_config.read.resolve(run_config.log)
    run_config = dataclasses.replace(run_config, read=read)
    n_poses = run_config.windows.window
    workers = min(len(detectors), usable_cpus()) if workers is None else int(workers)
    if client is None:  # a client's workers run them instead
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        check_local_processes(workers)
    rows = {}
    if client is not None:
        rows = _on_cluster(client, {name: (_log_row, run_config, name, configs[name]) for name in detectors}, progress)
    elif workers == 1:
        for name in detectors:
            rows[name] = _log_row(run_config, name, configs[name])
            if progress is not None:
                progress(1)
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # Each worker splits its chance draws over all the CPUs (association.batch_threads),
        # not over its share of them: the detectors' costs differ up to fifteenfold
        # (fr079: null 1.5 s, planar 23.5 s on one thread), and the last worker left
        # running should not leave the other cores idle.  While all run, the threads
        # take turns.
        with ProcessPoolExecutor(max_workers=min(workers, len(detectors))) as pool:  # one detector a process
            futures = {pool.submit(_log_row, run_config, name, configs[name]): name for name in detectors}
            for fut in as_completed(futures):
                rows[futures[fut]] = fut.result()
                if progress is not None:
                    progress(1)
    return CompareResult(Path(run_config.log).name, run_config.experiment.radius, n_poses,
                         [rows[d][0] for d in detectors], {name: configs[name].kwargs() for name in detectors},
                         paired_rows(detectors, {d: rows[d][1] for d in detectors}, run_config.experiment.seed,
                                     run_config.protocol.bootstrap))


#: Columns of ``compare.csv``: the metrics only, so that two runs can be diffed; the
#: detection times go to ``run.json`` (they vary from run to run).
CSV_COLUMNS = tuple(c for c in COLUMNS if c != "ms_per_scan")


def write_compare(result: CompareResult, run_dir: Path, config: dict | None = None, figure_options=None) -> list[Path]:
    """``compare.md`` (with ms/scan), ``compare.csv`` (:data:`CSV_COLUMNS`),
    ``compare.png`` (or the format and dpi of ``figure_options``, a
    :class:`gradedge.experiments.viz.figure_output.FigureOptions`), ``run.json``
    (provenance, ms/scan and the parameters of each detector: ``--set <name>.KEY`` is
    not in the shared config) and, given the resolved ``config`` tables,
    ``config.toml`` in ``run_dir``."""
    from gradedge.experiments.config import dump_toml
    from gradedge.experiments.viz.plots import new_figure
    from gradedge.experiments.results import write_run_json

    run_dir = Path(run_dir)
    if config is not None:
        (run_dir / "config.toml").write_text(dump_toml(config), encoding="utf-8")
    extra = {} if result.detectors is None else {"detector_config": result.detectors}
    write_run_json(run_dir, {}, ms_per_scan={r["detector"]: r["ms_per_scan"] for r in result.rows}, **extra)
    md = run_dir / "compare.md"
    md.write_text(f"# {result.source}: detectors compared (radius {result.radius:g} m)\n\n{result.markdown()}\n",
                  encoding="utf-8")
    path_csv = run_dir / "compare.csv"
    with open(path_csv, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        w.writeheader()
        for r in result.rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in CSV_COLUMNS})
    paired_csv = run_dir / "paired.csv"
    with open(paired_csv, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=PAIRED_COLUMNS)
        w.writeheader()
        for r in result.paired:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in PAIRED_COLUMNS})
    fig, ax = new_figure(figsize=(9, 4))
    x = np.arange(len(result.rows))
    names = [r["detector"] for r in result.rows]
    if any(r["kappa"] is not None for r in result.rows):
        # the headline: κ with its 95 % interval; a detector with no features has no bar
        k = np.array([np.nan if r["kappa"] is None else r["kappa"] for r in result.rows])
        lo = np.array([np.nan if r["kappa_ci95_low"] is None else r["kappa_ci95_low"] for r in result.rows])
        hi = np.array([np.nan if r["kappa_ci95_high"] is None else r["kappa_ci95_high"] for r in result.rows])
        ax.bar(x, np.nan_to_num(k), 0.6, yerr=np.nan_to_num(np.array([k - lo, hi - k])), capsize=3,
               label="κ, ε 0.2 m, 20 strongest a scan (95 % interval)")
        for i, r in enumerate(result.rows):
            if r["kappa"] is None:
                ax.text(i, 0.0, "no features", ha="center", va="bottom", fontsize=7, rotation=90)
        ax.set_ylabel("κ = (rate − chance) / (1 − chance)")
        ax.set_title(f"{result.source}: per-feature repeatability beyond chance")
    else:
        ax.bar(x - 0.2, [r["gain_all"] for r in result.rows], 0.4,
               label=f"gain: groups from all {result.n_poses} poses beyond the free edges")
        chance = np.array([r["chance_gain_all"] for r in result.rows])
        err = np.array([[c - r["chance_gain_all_lo"], r["chance_gain_all_hi"] - c]
                        for c, r in zip(chance, result.rows)]).T
        ax.bar(x + 0.2, chance, 0.4, yerr=err, capsize=3, label="chance gain, same density (95 % interval)")
        ax.set_ylabel(f"groups within {result.radius:g} m")
        ax.set_title(f"{result.source}: what each detector adds to the free edges, against chance")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.set_xticks(x, names, rotation=20)
    ax.legend(fontsize=8)
    if figure_options is None:
        png = run_dir / "compare.png"
        fig.savefig(png, dpi=130, bbox_inches="tight")
    else:
        from gradedge.experiments.viz.figure_output import save_figure

        png = save_figure(fig, run_dir / "compare", figure_options)
    return [md, path_csv, paired_csv, png]
