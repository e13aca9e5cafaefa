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
11     paper_     plan view of pose 0's sweep (the vehicle at (23, 15) m) with its 3σ
       outdoor    bounds and features (circles), the objects lettered A–D as the paper
12     paper_     every pose's features; stars: groups found from all five poses,
       outdoor    circles: from at least two (1 m, footnote 5); objects lettered A–D
=====  =========  ===================================================================

Figs. 3–11 use the scene's first pose; Figs. 11–12 come from the repeatability
experiment (:func:`gradedge.experiments.pipeline.scene_run.run_repeatability`) on ``paper_outdoor``
with the figures' detector and seed (scan of pose ``i``: ``default_rng([seed, i])``).
Randomness: the noisy scan of Fig. N's
scene draws from ``numpy.random.default_rng([seed, stream])`` with the stream listed
in :data:`SCANS`; the noise-free scans draw nothing.  The detector is the
experiment's default (:class:`gradedge.experiments.config.DetectorConfig()`, ``gradient``) at
the paper's 3σ gate, :data:`PAPER_GATE` (the bounds the paper draws), with the
scan's range limits; the captions record its resolved settings.

Each figure is written as ``figNN_<name>.png`` (or ``.pdf``/``.svg``: :mod:`gradedge.experiments.viz.figure_output`),
its data as ``figNN_<name>.npz``, and the captions — number, caption text, the resolved
ladar (:meth:`gradedge.sim.LadarConfig.to_dict`) and detector settings, seed, config and git
commit — in ``captions.md`` and ``captions.json``, not in the image (unless
``caption_in_figure``).

Letters: every lettered point is placed by :func:`gradedge.experiments.viz.labels.place_labels`,
clear of the other labels and markers.  One letter names one thing across Figs. 6–10:
:data:`POINT_LETTERS` gives each figure a block of its own (the paper's: Fig. 6 A, B,
E, F, G; Fig. 8 H–N; Fig. 9 P–R; Fig. 10 S–Y), primed past the block's end (H′ … N′,
H″ …).  Figs. 11–12 letter the scene's objects A–D as the paper does
(:data:`PAPER_OBJECTS`); the paper's own lettering reuses A and B there for objects,
not points, and so does this.

Importing this module is cheap: numpy, matplotlib, the simulator and PyBullet are
imported inside the functions that need them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["SCANS", "FIGURES", "ScanSpec", "FigureSpec", "FigureData", "PAPER_GATE", "gradient_trace", "figure_data",
           "figure_note", "point_letters", "object_letters", "paper_detector", "in_window", "pose_text", "ladar_text"]


#: The gate of the paper's figures: D > 9, its 3σ bounds (the detector's default is 16).
PAPER_GATE = 9.0


@dataclass(frozen=True)
class ScanSpec:
    """One simulated sweep: scene, pose index, ladar overrides, random stream (None: no randomness)."""

    scene: str
    pose_index: int = 0
    ladar: tuple = ()  # (key, value) pairs for gradedge.sim.LadarConfig
    stream: int | None = None

    def ladar_dict(self) -> dict:
        return dict(self.ladar)


@dataclass(frozen=True)
class FigureSpec:
    """One figure: its number, file stem, the paper's caption and how it is made.

    ``kind``: "gradient" (Figs. 3–5), "construction" (Fig. 6), "bounds" (Figs. 7–10),
    "plan" (Fig. 11) or "repeat" (Fig. 12).  ``lettered``: its features get the letters of
    :func:`point_letters`.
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
    lettered: bool = False
    note: str = ""


#: The scans behind the figures, by key.
SCANS: dict[str, ScanSpec] = {
    "wall_los": ScanSpec("wall", ladar=(("noise", "ideal"), ("beam_divergence", 0.0))),
    "wall": ScanSpec("wall", stream=4),
    "cliff_los": ScanSpec("cliff", ladar=(("noise", "ideal"), ("beam_divergence", 0.0))),
    "cliff": ScanSpec("cliff", stream=5),
    "built_up": ScanSpec("built_up", ladar=(("angle_min", 0.0),), stream=7),
    "trees": ScanSpec("trees", stream=10),
}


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
                    ".upper: bound ∓ {k}√s), clipped to the plot; stars: gradient features. At this scale the "
                    "gate hugs the range; the lower panel shows it about the range (symmetric log scale): a "
                    "feature is where a dashed curve crosses zero."),
    FigureSpec(8, "built_up_zoom", "Zoomed view of a section of figure 7. The stars represent detected "
               "features.", "bounds", "built_up", window=(4.1, 6.1), lettered=True,
               note="Scan angles 4.1-6.1 rad as in the paper: the two walls of the built_up scene meeting at "
                    "their corner (about 5.09 rad)."),
    FigureSpec(9, "cliff_bounds", "3 sigma bounds and range data when scanning a cliff face.", "bounds", "cliff",
               lettered=True, note="The scan of Fig. 5."),
    FigureSpec(10, "trees_bounds", "3 sigma bounds and range data when scanning a cluster of trees.", "bounds",
               "trees", lettered=True),
    FigureSpec(11, "outdoor_plan", "3σ bounds and range readings when scanning a cluster of trees (at A), a jagged "
               "cliff face (at B), a large circular enclosure (at C) and a wall (at D). The circles represent "
               "detected features.", "plan",
               note="Plan view of one full sweep from the first pose, the vehicle (triangle) at (23, 15) m as in "
                    "the paper; dashed: the {k}σ bounds (lower and upper) as points along each bearing."),
    FigureSpec(12, "outdoor_repeatability", "Detected features from several positions within the environment "
               "recorded in figure 11. The features marked as stars were successfully detected from all five "
               "positions, those marked as circles were detected from at least 2 positions.", "repeat",
               note="Five poses (triangles); features within 1 m of each other (footnote 5) form one group, drawn "
                    "at its centre; circles are the groups of 2-4 poses (the stars are not drawn twice); small "
                    "grey dots: every pose's features; crosses: the scene's view-independent edges seen from "
                    "some pose. The paper's figure title says 'figure 12'; it means Fig. 11."),
)


#: The scene of Figs. 11-12.
REPEAT_SCENE = "paper_outdoor"


#: The paper's objects of Figs. 11-12 (Section 5): letter, the scene object kind it is, the paper's words.
#: An object of the scene gets the letter of its kind; the kinds are unique in paper_outdoor.
PAPER_OBJECTS = (("A", "tree_cluster", "tree cluster"), ("B", "rock_face", "jagged rock face"),
                 ("C", "enclosure", "large circular enclosure"), ("D", "brick_wall", "brick wall"))


#: Each figure's own block of point letters: Fig. 6's construction points and the features of Figs. 8-10,
#: the paper's (it skips I and O).  The blocks are disjoint, so no letter names two things.
POINT_LETTERS = {6: "ABEFG", 8: "HJKLMN", 9: "PQR", 10: "STUVWXY"}


def point_letters(number: int, count: int) -> list[str]:
    """The first ``count`` letters of Fig. ``number``'s block: the block, then primed (H′ … N′, H″ …)."""
    block = POINT_LETTERS[number]
    primes = ("", "\u2032", "\u2033", "\u2034")  # ′ ″ ‴, then ′ repeated

    def mark(n):
        return primes[n] if n < len(primes) else "\u2032" * n

    return [block[k % len(block)] + mark(k // len(block)) for k in range(count)]


def object_letters(scene) -> dict:
    """``{object index: (letter, paper's words)}`` for the objects of ``scene`` whose kind
    is one of :data:`PAPER_OBJECTS` and unique in the scene; others get no letter."""
    out = {}
    for letter, kind, words in PAPER_OBJECTS:
        hits = [i for i, o in enumerate(scene.objects) if o.kind == kind]
        if len(hits) == 1:
            out[hits[0]] = (letter, words)
    return out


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
    repeat: object = None  # the RepeatabilityResult of Figs. 11-12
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


def pose_text(pose):
    x, y, h = pose
    return f"({x:g} m, {y:g} m, {math.degrees(h):g}°)"


def ladar_text(cfg) -> str:
    noise = cfg.noise.to_dict()
    sweep = "full 2π sweep" if cfg.full_sweep else f"fov {math.degrees(cfg.fov):g}°"
    return (f"noise {noise.get('model', noise)}, beam divergence {cfg.beam_divergence * 1e3:g} mrad "
            f"({cfg.sub_rays} sub-ray{'s' if cfg.sub_rays > 1 else ''}), γ = {math.degrees(cfg.angle_increment):g}°, "
            f"{sweep} from {cfg.angle_min:g} rad, range {cfg.range_min:g}–{cfg.range_max:g} m")


def _simulate(keys, seed):
    """Simulate the scans named by ``keys``; returns {key: (scan, LadarConfig, pose)}."""
    import numpy as np

    import gradedge.scenes as scenes
    import gradedge.sim as sim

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


def figure_note(spec: FigureSpec, gate) -> str:
    """``spec.note`` with its ``{k}`` the gate's σ count (√gate), as the legends name the
    bounds: the paper's gate 9 is 3σ, the detector's default 16 is 4σ."""
    return spec.note.replace("{k}", f"{math.sqrt(gate):.3g}" if gate else "√gate")


def paper_detector():
    """The detector the figures use by default: the gradient filter at :data:`PAPER_GATE`."""
    from gradedge.experiments.config import DetectorConfig

    return DetectorConfig(gate=PAPER_GATE)


def _detect(scan, cfg=None):
    import gradedge as ge

    cfg = cfg or paper_detector()
    det = ge.make_detector(cfg.name, scan.angle_increment, range_min=scan.range_min,
                           range_max=scan.range_max, **cfg.kwargs())
    # run through gradedge.detect: a plugin gets read-only arrays, and what it raises is named
    return ge.detect_scan(scan, detector=cfg.name, **cfg.kwargs()), det.config()


def _object_anchor(obj):
    """A point on the object (m): the vertex of its mesh nearest the centre of its plan
    footprint, so that a letter beside it sits at the object (the centre of an L-shaped
    wall or a ring is not on it)."""
    import numpy as np

    v = np.asarray(obj.vertices)[:, :2]
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    return v[int(np.argmin(np.sum((v - centre) ** 2, axis=1)))]


def _repeat_data(seed, detector):
    """The repeatability experiment behind Figs. 11-12, on :data:`REPEAT_SCENE`."""
    from gradedge.experiments.config import ExperimentConfig
    from gradedge.experiments.pipeline.scene_run import run_repeatability

    return run_repeatability(ExperimentConfig(scene=REPEAT_SCENE, seed=seed, detector=detector or paper_detector()))


def _repeat_figure(spec, result, seed, cap):
    import numpy as np

    import gradedge as ge

    scene, cfg = result.scene, result.config
    run0 = result.runs[0]
    det = ge.make_detector(cfg.detector.name, run0.scan.angle_increment, range_min=run0.scan.range_min,
                           range_max=run0.scan.range_max, **cfg.detector.kwargs())
    letters = object_letters(scene)
    objects = {}
    for i, (letter, words) in sorted(letters.items(), key=lambda kv: kv[1][0]):
        o = scene.objects[i]
        objects[letter] = {"object": o.name, "kind": o.kind, "paper": words,
                           "label_at_m": [round(float(c), 3) for c in _object_anchor(o)]}
    cap.update(scene=scene.name, ladar=cfg.ladar_config().to_dict(), detector=det.config(),
               rng=f"numpy.random.default_rng([{seed}, i]) for the scan of pose i", objects=objects,
               object_mapping=("Section 5 names the objects 'A: Tree cluster, B: Jagged rock face, C: Large "
                               "circular enclosure and D: Brick wall'; each letter goes to the one object of "
                               f"{scene.name} of that kind (tree_cluster, rock_face, enclosure, brick_wall). "
                               "The scene file names its objects A-D the same way. Each letter is placed "
                               "beside the point of its object's mesh nearest the centre of the object's plan "
                               "footprint (label_at_m), with a leader line where that point is crowded."))
    fd = FigureData(spec, cap, repeat=result)
    if spec.kind == "plan":
        scan = run0.scan
        cap["rng"] = f"numpy.random.default_rng([{seed}, 0])"
        cap.update(pose_index=0, pose=[float(v) for v in scene.poses[0]],
                   features_shown=len(run0.features), features_in_scan=len(run0.features))
        fd.scan, fd.detection = scan, run0.detection
        fd.arrays = {"bearing": scan.bearings, "range": np.where(scan.valid, scan.ranges, np.nan),
                     "lower": run0.detection.lower, "upper": run0.detection.upper,
                     "features_xy": run0.features.xy, "pose": np.asarray(scene.poses[0], float)}
    else:
        assoc = result.association()
        n = len(result.runs)
        cap.update(pose_index=None, poses=[[float(v) for v in p] for p in scene.poses], radius_m=assoc.radius,
                   groups_all_poses=int(np.sum(assoc.sizes == n)),
                   groups_two_to_n_minus_one=int(np.sum((assoc.sizes >= 2) & (assoc.sizes < n))),
                   paper_all_poses=18, features_per_pose=[len(r.features) for r in result.runs],
                   free_features_per_pose=[int(r.scored.free.sum()) for r in result.runs])
        fd.arrays = {"features_xy": np.concatenate([r.features.xy for r in result.runs]),
                     "features_pose": np.concatenate([np.full(len(r.features), p) for p, r in enumerate(result.runs)]),
                     "group_centres": assoc.centres, "group_sizes": assoc.sizes,
                     "poses": np.asarray(scene.poses, float)}
    return fd


def figure_data(seed: int = 0, progress=None, detector=None) -> list[FigureData]:
    """Simulate and detect everything Figs. 3–12 draw; deterministic for a seed.

    ``progress`` (optional) is called with a step count once per figure.
    """
    import numpy as np

    from gradedge.experiments.viz.paper_figures_plots import construction

    needed = sorted({k for f in FIGURES for k in (f.scan, f.reference) if k})
    scans = _simulate(needed, seed)
    detections = {}
    repeat = None
    out = []
    for spec in FIGURES:
        note = figure_note(spec, (detector or paper_detector()).gate)
        cap = {"figure": spec.number, "file": f"fig{spec.number:02d}_{spec.name}",
               "paper_caption": spec.paper_caption, "note": note, "seed": seed}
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
        elif spec.kind in ("plan", "repeat"):
            if repeat is None:
                repeat = _repeat_data(seed, detector)
            out.append(_repeat_figure(spec, repeat, seed, cap))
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
                sel = in_window(scan.bearings, fd.window)
                idx = fd.detection.indices
                cap["features_shown"] = int(np.sum(sel[idx])) if idx.size else 0
                cap["features_in_scan"] = int(idx.size)
                if spec.lettered:
                    cap["letters"] = point_letters(spec.number, cap["features_shown"])
            cap["window_rad"] = None if fd.window is None else [round(fd.window[0], 4), round(fd.window[1], 4)]
            fd.arrays = arrays
            out.append(fd)
        if spec.kind == "construction":
            cap["letters"] = list(POINT_LETTERS[6])
        if progress is not None:
            progress(1)
    return out


def in_window(b, window):
    import numpy as np

    if window is None:
        return np.ones(b.shape, bool)
    return (b >= window[0]) & (b <= window[1])
