"""``gradedge figures``: the paper's Figs. 3–10 reproduced from the simulator.

=====  =========  ===================================================================
Fig.   scene      what it shows
=====  =========  ===================================================================
3      wall       range and Δ dy_s/dx_s (Section 2) vs scan angle, noise-free line of
                  sight (``noise="ideal"``, ``beam_divergence=0``)
4      wall       the same with the AMCW default noise and beam (the "recorded" wall),
                  the Fig. 3 curves beside it
5      cliff      range and Δ on the rock face, AMCW, noise-free curves beside it
6      —          the construction of d⁻ and d⁺ (Eqs. 2–3) from A, B, E, checked against
                  :func:`gradedge.geometry.range_bounds`
7      built_up   a full 2π sweep (scan angle 0..2π: ``angle_min = 0``) with the applied
                  3σ gate (dashed) and the detected features (stars)
8      built_up   Fig. 7 zoomed to scan angles 4.1–6.1 rad: the two walls and their
                  corner, features lettered from H as in the paper
9      cliff      3σ gate and range data on the rock face (the scan of Fig. 5), features
                  lettered from P
10     trees      3σ gate and range data on the tree clusters, features lettered from S
=====  =========  ===================================================================

Every figure uses the scene's first pose.  Randomness: the noisy scan of Fig. N's
scene draws from ``numpy.random.default_rng([seed, stream])`` with the stream listed
in :data:`SCANS`; the noise-free scans draw nothing.  The detector is the
experiment's default (:class:`experiments.config.DetectorConfig()`, ``gradient``) at
the paper's 3σ gate, :data:`PAPER_GATE` (the bounds the paper draws), with the
scan's range limits; the captions record its resolved settings.

Each figure is written as ``figNN_<name>.png`` with its caption drawn under it, its
data as ``figNN_<name>.npz``, and all captions with the resolved ladar
(:meth:`sim.LadarConfig.to_dict`) and detector settings in ``captions.md`` and
``captions.json``.

Importing this module is cheap: numpy, matplotlib, the simulator and PyBullet are
imported inside the functions that need them.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SCANS", "FIGURES", "ScanSpec", "FigureSpec", "FigureData", "gradient_trace", "figure_data",
           "make_figures", "add_parser", "cmd_figures"]

#: The gate of the paper's figures: D > 9, its 3σ bounds (the detector's default is 16).
PAPER_GATE = 9.0


@dataclass(frozen=True)
class ScanSpec:
    """One simulated sweep: scene, pose index, ladar overrides, random stream (None: no randomness)."""

    scene: str
    pose_index: int = 0
    ladar: tuple = ()  # (key, value) pairs for sim.LadarConfig
    stream: int | None = None

    def ladar_dict(self) -> dict:
        return dict(self.ladar)


#: The scans behind the figures, by key.
SCANS: dict[str, ScanSpec] = {
    "wall_los": ScanSpec("wall", ladar=(("noise", "ideal"), ("beam_divergence", 0.0))),
    "wall": ScanSpec("wall", stream=4),
    "cliff_los": ScanSpec("cliff", ladar=(("noise", "ideal"), ("beam_divergence", 0.0))),
    "cliff": ScanSpec("cliff", stream=5),
    "built_up": ScanSpec("built_up", ladar=(("angle_min", 0.0),), stream=7),
    "trees": ScanSpec("trees", stream=10),
}


@dataclass(frozen=True)
class FigureSpec:
    """One figure: its number, file stem, the paper's caption and how it is made.

    ``kind``: "gradient" (Figs. 3–5), "construction" (Fig. 6) or "bounds" (Figs. 7–10).
    ``window``: scan-angle range (rad) shown, or None for the valid samples plus a margin
    (or the whole sweep if ``full`` is set).
    """

    number: int
    name: str
    paper_caption: str
    kind: str
    scan: str | None = None
    reference: str | None = None
    window: tuple | None = None
    full: bool = False
    letters: str | None = None
    note: str = ""


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec(3, "wall_line_of_sight", "Simulated line-of-sight data and Δ dy_s/dx_s versus scanning angle as "
               "the sensor scans a wall.", "gradient", "wall_los",
               note="Noise-free: Δ is zero along the plane to rounding (Eq. 1 holds exactly); the wall is seen "
                    "against open sky, so its ends are where the returns stop (dotted lines), not peaks of Δ."),
    FigureSpec(4, "wall_noisy", "Recorded line-of-sight data and Δ dy_s/dx_s versus scanning angle as the "
               "sensor scans a wall.", "gradient", "wall", reference="wall_los",
               note="'Recorded' = the AMCW noise model: the numerically differentiated Δ is dominated by range "
                    "noise; the noise-free curves of Fig. 3 are drawn in orange."),
    FigureSpec(5, "cliff_gradient", "Recorded line-of-sight data and Δ dy_s/dx_s versus scanning angle as the "
               "sensor scans a rocky cliff face.", "gradient", "cliff", reference="cliff_los",
               note="AMCW noise; the noise-free line-of-sight curves of the same pose are drawn in orange: the "
                    "noise-free Δ shows the rock's own changes of gradient, the noisy one buries them."),
    FigureSpec(6, "bounds_construction", "Predicted bounds for range reading d_{i+3} (FG), based on a negative "
               "or positive change in gradient equal in magnitude to the previous change (gradient BE).",
               "construction"),
    FigureSpec(7, "built_up_sweep", "3 sigma bounds and range readings when scanning a built-up area.", "bounds",
               "built_up", full=True,
               note="Scan angle 0..2π (angle_min = 0). Dashed: the gate actually applied (DetectionResult.lower, "
                    ".upper: bound ∓ 3√s), clipped to the plot; stars: gradient features. At this scale the "
                    "gate hugs the range; the lower panel shows it about the range (symmetric log scale): a "
                    "feature is where a dashed curve crosses zero."),
    FigureSpec(8, "built_up_zoom", "Zoomed view of a section of figure 7. The stars represent detected "
               "features.", "bounds", "built_up", window=(4.1, 6.1), letters="H",
               note="Scan angles 4.1-6.1 rad as in the paper: the two walls of the built_up scene meeting at "
                    "their corner (about 5.09 rad)."),
    FigureSpec(9, "cliff_bounds", "3 sigma bounds and range data when scanning a cliff face.", "bounds", "cliff",
               letters="P", note="The scan of Fig. 5."),
    FigureSpec(10, "trees_bounds", "3 sigma bounds and range data when scanning a cluster of trees.", "bounds",
               "trees", letters="S"),
)

#: Fig. 6's three ranges (m) and increment (rad): large enough γ to see the construction.
CONSTRUCTION = {"d_i": 5.0, "d_i1": 5.3, "d_i2": 5.5, "gamma_deg": 12.0}

_MARGIN = 0.08  # rad either side of the valid samples in Figs. 3-5, 9, 10


@dataclass(eq=False)
class FigureData:
    """Everything one figure draws, and its caption record (``caption`` is JSON-ready)."""

    spec: FigureSpec
    caption: dict
    scan: object = None
    detection: object = None
    delta: object = None
    reference: tuple | None = None
    window: tuple | None = None
    construction: object = None
    arrays: dict = field(default_factory=dict)

    @property
    def stem(self) -> str:
        return f"fig{self.spec.number:02d}_{self.spec.name}"


def gradient_trace(scan):
    """Section 2's Δ dy_s/dx_s at every sample as the middle point B of a triple.

    ``Δ[i] = gradient_change(d[i-1], d[i], d[i+1], γ)`` when all three samples are
    valid, else NaN.  Returns (n,) float.
    """
    import numpy as np

    from gradedge.geometry import gradient_change

    r, v = scan.ranges, scan.valid
    out = np.full(r.shape, np.nan)
    if r.size >= 3:
        ok = v[:-2] & v[1:-1] & v[2:]
        with np.errstate(invalid="ignore", divide="ignore"):
            d = gradient_change(r[:-2], r[1:-1], r[2:], scan.angle_increment)
        out[1:-1] = np.where(ok, d, np.nan)
    return out


def _valid_window(scan, margin=_MARGIN):
    import numpy as np

    b = scan.bearings[scan.valid]
    if b.size == 0:
        return (float(scan.bearings[0]), float(scan.bearings[-1]))
    return (float(np.min(b)) - margin, float(np.max(b)) + margin)


def _pose_text(pose):
    x, y, h = pose
    return f"({x:g} m, {y:g} m, {math.degrees(h):g}°)"


def _ladar_text(cfg) -> str:
    noise = cfg.noise.to_dict()
    sweep = "full 2π sweep" if cfg.full_sweep else f"fov {math.degrees(cfg.fov):g}°"
    return (f"noise {noise.get('model', noise)}, beam divergence {cfg.beam_divergence * 1e3:g} mrad "
            f"({cfg.sub_rays} sub-ray{'s' if cfg.sub_rays > 1 else ''}), γ = {math.degrees(cfg.angle_increment):g}°, "
            f"{sweep} from {cfg.angle_min:g} rad, range {cfg.range_min:g}–{cfg.range_max:g} m")


def _simulate(keys, seed):
    """Simulate the scans named by ``keys``; returns {key: (scan, LadarConfig, pose)}."""
    import numpy as np

    import scenes
    import sim

    out = {}
    by_scene: dict[str, list[str]] = {}
    for k in keys:
        by_scene.setdefault(SCANS[k].scene, []).append(k)
    for scene_name, ks in by_scene.items():
        scene = scenes.load(scene_name)
        with sim.World(scene) as world:
            for k in ks:
                spec = SCANS[k]
                ladar = sim.Ladar(sim.LadarConfig.from_dict(spec.ladar_dict()))
                pose = scene.poses[spec.pose_index]
                rng = None if spec.stream is None else np.random.default_rng([seed, spec.stream])
                out[k] = (ladar.scan(world, pose, rng), ladar.config, pose)
    return out


def paper_detector():
    """The detector the figures use by default: the gradient filter at :data:`PAPER_GATE`."""
    from experiments.config import DetectorConfig

    return DetectorConfig(gate=PAPER_GATE)


def _detect(scan, cfg=None):
    import gradedge as ge

    cfg = cfg or paper_detector()
    det = ge.make_detector(cfg.name, scan.angle_increment, range_min=scan.range_min,
                           range_max=scan.range_max, **cfg.kwargs())
    return det.run(scan.ranges, scan.variances), det.config()


def figure_data(seed: int = 0, progress=None, detector=None) -> list[FigureData]:
    """Simulate and detect everything Figs. 3–10 draw; deterministic for a seed.

    ``progress`` (optional) is called with a step count once per figure.
    """
    import numpy as np

    from experiments.paper_figures_plots import construction

    needed = sorted({k for f in FIGURES for k in (f.scan, f.reference) if k})
    scans = _simulate(needed, seed)
    detections = {}
    out = []
    for spec in FIGURES:
        cap = {"figure": spec.number, "file": f"fig{spec.number:02d}_{spec.name}.png",
               "paper_caption": spec.paper_caption, "note": spec.note, "seed": seed}
        if spec.kind == "construction":
            c = CONSTRUCTION
            con = construction(c["d_i"], c["d_i1"], c["d_i2"], math.radians(c["gamma_deg"]))
            cap.update(scene=None, pose=None, ladar=None, detector=None, rng=None, inputs=dict(c),
                       d_minus_eq2=con.d_minus, d_plus_eq3=con.d_plus, d_minus_intersection=con.t_minus,
                       d_plus_intersection=con.t_plus, delta=con.delta, delta_measured_in_frame=con.slope_BE,
                       note=("Drawn from gradedge.geometry.range_bounds and gradient_change; F and G are also "
                             "found by intersecting the two lines from E with the next ray, and agree to "
                             f"{max(abs(con.d_minus - con.t_minus), abs(con.d_plus - con.t_plus)):.1e} m."))
            arrays = {"A": con.A, "B": con.B, "E": con.E, "F": con.F, "G": con.G,
                      "bounds_eq": np.array([con.d_minus, con.d_plus]),
                      "bounds_intersection": np.array([con.t_minus, con.t_plus])}
            out.append(FigureData(spec, cap, construction=con, arrays=arrays))
        else:
            scan, lcfg, pose = scans[spec.scan]
            sspec = SCANS[spec.scan]
            cap.update(scene=sspec.scene, pose_index=sspec.pose_index, pose=[float(v) for v in pose],
                       ladar=lcfg.to_dict(),
                       rng=None if sspec.stream is None else f"numpy.random.default_rng([{seed}, {sspec.stream}])")
            fd = FigureData(spec, cap, scan=scan)
            arrays = {"bearing": scan.bearings, "range": np.where(scan.valid, scan.ranges, np.nan),
                      "variance": scan.variances}
            if spec.kind == "gradient":
                fd.delta = gradient_trace(scan)
                arrays["delta"] = fd.delta
                cap["detector"] = None
                cap["gradient"] = "gradedge.geometry.gradient_change over consecutive triples of valid samples"
                if spec.reference:
                    ref, rcfg, _ = scans[spec.reference]
                    fd.reference = (np.where(ref.valid, ref.ranges, np.nan), gradient_trace(ref))
                    arrays["reference_range"], arrays["reference_delta"] = fd.reference
                    cap["reference_ladar"] = rcfg.to_dict()
                fd.window = spec.window or _valid_window(scans[spec.reference or spec.scan][0])
            else:
                if spec.scan not in detections:
                    detections[spec.scan] = _detect(scan, detector)
                fd.detection, cap["detector"] = detections[spec.scan]
                arrays.update(lower=fd.detection.lower, upper=fd.detection.upper, D=fd.detection.D,
                              features=fd.detection.indices)
                fd.window = spec.window or (None if spec.full else _valid_window(scan))
                sel = _in_window(scan.bearings, fd.window)
                idx = fd.detection.indices
                cap["features_shown"] = int(np.sum(sel[idx])) if idx.size else 0
                cap["features_in_scan"] = int(idx.size)
            cap["window_rad"] = None if fd.window is None else [round(fd.window[0], 4), round(fd.window[1], 4)]
            fd.arrays = arrays
            out.append(fd)
        if progress is not None:
            progress(1)
    return out


def _in_window(b, window):
    import numpy as np

    if window is None:
        return np.ones(b.shape, bool)
    return (b >= window[0]) & (b <= window[1])


def _caption_text(fd: FigureData) -> str:
    """The short caption drawn under a figure."""
    cap, spec = fd.caption, fd.spec
    head = f"Fig. {spec.number} (paper): {spec.paper_caption}"
    if spec.kind == "construction":
        c = CONSTRUCTION
        con = fd.construction
        body = (f"Reproduced with d_i = {c['d_i']:g} m, d_i+1 = {c['d_i1']:g} m, d_i+2 = {c['d_i2']:g} m, "
                f"γ = {c['gamma_deg']:g}°: Δ = {con.delta:.4f}; Eq. 2 d⁻ = {con.d_minus:.4f} m (F), Eq. 3 "
                f"d⁺ = {con.d_plus:.4f} m (G); by line intersection {con.t_minus:.4f} m and {con.t_plus:.4f} m. "
                "y_s points away from the sensor (the sign convention of gradient_change).")
        return head + "\n" + body
    from sim import LadarConfig

    lcfg = LadarConfig.from_dict(cap["ladar"])
    body = (f"Simulated: scene '{cap['scene']}', pose {cap['pose_index']} {_pose_text(cap['pose'])}; "
            f"ladar {_ladar_text(lcfg)}; "
            + (f"random stream {cap['rng']}" if cap["rng"] else "no randomness") + ".")
    if cap.get("detector"):
        d = cap["detector"]
        body += (f" Detector {d['detector']} (gate D > {d['gate']:g}, update {d.get('update', '-')}), "
                 f"{cap['features_shown']} of {cap['features_in_scan']} gradient features shown.")
    if spec.note:
        body += " " + spec.note
    return head + "\n" + body


def _render(fd: FigureData, path: Path):
    import numpy as np

    from experiments import paper_figures_plots as pp
    from experiments.plots import new_figure, range_bearing

    spec = fd.spec
    if spec.kind == "gradient":
        fig, (ax_r, ax_d) = new_figure(2, 1, figsize=(9, 6.2), sharex=True,
                                       gridspec_kw={"height_ratios": [1.2, 1.0]})
        scan = fd.scan
        sel = _in_window(scan.bearings, fd.window)
        b = np.where(sel, scan.bearings, np.nan)
        r = np.where(sel & scan.valid, scan.ranges, np.nan)
        ref = None if fd.reference is None else tuple(np.where(sel, a, np.nan) for a in fd.reference)
        v = np.flatnonzero(scan.valid & sel)
        marks = [(float(scan.bearings[v[0]]), "first / last return"), (float(scan.bearings[v[-1]]),
                                                                     "first / last return")] if v.size else []
        lim = None
        if spec.reference is None:  # noise-free: a fixed scale, the rounding-level values named in the legend
            lim = max(pp.clip_limit(fd.delta, quantile=1.0, factor=1.3), 0.1)
        label = "range (line of sight, noise-free)" if spec.reference is None else "range (AMCW noise)"
        pp.range_and_gradient(ax_r, ax_d, b, r, np.where(sel, fd.delta, np.nan), reference=ref, marks=marks,
                              label=label, ylim_delta=lim)
        ax_d.set_xlim(*fd.window)
        ax_r.set_title(f"Fig. {spec.number}: {fd.caption['scene']}", fontsize=10)
    elif spec.kind == "construction":
        fig, ax = new_figure(figsize=(8, 6.5))
        pp.bounds_construction(ax, fd.construction)
        ax.set_title("Fig. 6: predicted bounds d⁻ (F) and d⁺ (G) for the next range", fontsize=10)
    else:
        fig, (ax, ax_g) = new_figure(2, 1, figsize=(11, 6.4) if spec.full else (9, 6.4), sharex=True,
                                     gridspec_kw={"height_ratios": [2.0, 1.0]})
        scan, det = fd.scan, fd.detection
        sel = _in_window(scan.bearings, fd.window)
        range_bearing(ax, scan, det, window=fd.window, gate=PAPER_GATE)
        ax.set_xlabel("")
        if fd.window is not None:
            ax.set_xlim(*fd.window)
            r = scan.ranges[sel & scan.valid]
            if r.size:
                pad = 0.15 * (r.max() - r.min()) + 0.5
                ax.set_ylim(max(0.0, r.min() - pad), r.max() + pad)
        else:
            ax.set_xlim(scan.bearings[0], scan.bearings[-1])
        ax.grid(alpha=0.25)
        if spec.letters:
            pp.letter_features(ax, scan.bearings, scan.ranges, det.indices, sel, start=spec.letters)
        pp.gate_margins(ax_g, scan.bearings, np.where(scan.valid, scan.ranges, np.nan), det.lower, det.upper,
                        det.indices, sel)
        ax.set_title(f"Fig. {spec.number}: {fd.caption['scene']}", fontsize=10)
    pp.caption_below(fig, _caption_text(fd), width=140 if (spec.kind == "bounds" and spec.full) else 115)
    fig.savefig(path, dpi=120, bbox_inches="tight")


def _captions_md(data: list[FigureData], records: list[dict], seed: int) -> str:
    """captions.md from the figures and their JSON-clean caption records (as in captions.json)."""
    import json

    lines = ["# Figures 3–10 of Adams, reproduced in simulation", "",
             f"Made by `gradedge figures --seed {seed}` (`experiments.figures.make_figures`). Each entry gives "
             "the scene, pose, resolved ladar settings (`sim.LadarConfig.to_dict()`), detector settings and "
             "random stream that made the figure; the data drawn is in the `.npz` beside each PNG.", ""]
    for fd, cap in zip(data, records):
        lines += [f"## Fig. {fd.spec.number} — `{cap['file']}`", "", _caption_text(fd).replace("\n", "\n\n"), ""]
        rest = {k: v for k, v in cap.items() if k not in ("figure", "file", "paper_caption", "note")}
        lines += ["```json", json.dumps(rest, indent=2, ensure_ascii=False), "```", ""]
    return "\n".join(lines)


def make_figures(out_dir: Path, seed: int = 0, progress=None, detector=None) -> list[Path]:
    """Write Figs. 3–10 (PNG + npz), ``captions.md`` and ``captions.json`` into ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        Existing or new folder.
    seed : int
        Seed of the noisy scans (see the module docstring).
    progress : callable or None
        Called with a step count: once per figure simulated and once per figure drawn
        (``2 * len(FIGURES)`` in all).

    Returns
    -------
    list of Path
        The files written, figures in order, then the captions.
    """
    import json

    import numpy as np

    from experiments.results import write_json

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data = figure_data(seed, progress, detector)
    paths = []
    for fd in data:
        png = out_dir / f"{fd.stem}.png"
        _render(fd, png)
        npz = out_dir / f"{fd.stem}.npz"
        np.savez_compressed(npz, **{k: np.asarray(v) for k, v in fd.arrays.items()})
        paths += [png, npz]
        if progress is not None:
            progress(1)
    js = out_dir / "captions.json"
    write_json(js, {"seed": seed, "figures": [fd.caption for fd in data]})  # NaN/inf -> null, numpy -> Python
    records = json.loads(js.read_text(encoding="utf-8"))["figures"]
    md = out_dir / "captions.md"
    md.write_text(_captions_md(data, records, seed), encoding="utf-8")
    return paths + [md, js]


# --------------------------------------------------------------------------- CLI
def cmd_figures(args) -> int:
    """``gradedge figures``: write the figures into a results folder, complete or absent."""
    import dataclasses
    import time

    from experiments.config import DetectorConfig, detector_with_sets, dump_toml
    from experiments.results import RunDir, write_run_json

    detector = paper_detector()
    if args.detector is not None:
        # the paper's gate 9 is a χ² gate: it stays for the gradient family, any other
        # detector brings its own default
        detector = DetectorConfig(name=args.detector)
        if detector.takes_update:
            detector = DetectorConfig(name=args.detector, gate=PAPER_GATE)
    detector = detector_with_sets(detector, args.set, "figures")
    with RunDir(args.out, "figures") as run:
        bar = None
        step = None
        if not args.quiet:
            from tqdm import tqdm

            bar = tqdm(total=2 * len(FIGURES), desc="figures", unit="step", file=sys.stderr, leave=False)
            step = bar.update
        t0 = time.perf_counter()
        try:
            paths = make_figures(run.path, seed=args.seed, progress=step, detector=detector)
        finally:
            if bar is not None:
                bar.close()
        write_run_json(run.path, {"total_s": time.perf_counter() - t0}, seed=args.seed)
        (run.path / "config.toml").write_text(dump_toml({
            "figures": {"seed": args.seed},
            "detector": {k: v for k, v in dataclasses.asdict(detector).items() if v is not None},
        }), encoding="utf-8")
    n = sum(p.suffix == ".png" for p in paths)
    print(f"{n} figures (Figs. 3-10) with captions.md -> {run.final}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge figures [--out results/] [--seed 0] [--detector NAME] [--quiet]``."""
    p = subparsers.add_parser("figures", help="reproduce the paper's Figs. 3-10 from the simulator")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the noisy scans (default 0)")
    p.add_argument("--detector", help="the detector whose features and traces are drawn (default gradient at the "
                   "paper's gate 9; another detector at its own default gate), or module:Class (docs/plugins.md)")
    p.add_argument("--set", action="append", default=[], metavar="detector.KEY=VALUE",
                   help="set a key of the figures' detector (repeatable; default the gradient filter at the "
                        "paper's gate 9): --set detector.gate=16")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_figures)
    return p
