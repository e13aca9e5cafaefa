"""One run for every source: frames → features → windows → the protocol's scores.

``run(source, detector, settings)`` takes any source of windows
(:mod:`gradedge.experiments.sources.frames`: a simulated scene with a 2-D or multi-beam
sensor, a CARMEN log, a ROS bag) and a detector, and returns a :class:`RunResult`:

1. **Features.**  Every ring of every frame through the detector on its own (the
   events a ring gives alone, :func:`gradedge.detect_scan`), each break placed on its
   occluding side (:func:`gradedge.experiments.scoring.features.features_from_events`),
   with its strength (:attr:`gradedge.Event.strength`).  Features on a sample where
   the ``null`` detector places one — an edge against no return — are *free*: reported
   apart, never scored as the detector's own.
2. **Repeatability** (:mod:`gradedge.experiments.scoring.protocol`): per window, the pairs of
   poses, one-to-one within ε over what both poses see, at matched density, against
   chance; κ with its interval over windows.  Scored as each window comes
   (:class:`~gradedge.experiments.scoring.protocol_stream.TableStream`, the numbers of
   scoring them all at once): a run holds a window's scans and views while its cells
   are made (and those of windows whose cells at some count are still undecided, up to
   :data:`~gradedge.experiments.scoring.protocol_stream.HOLD_BYTES`), then only its
   features (a 2-D scene's with their frames: their truth is scored at the end).
3. **The paper's count**, as a reproduction line: features of window 0 found from all
   its poses within 1 m (footnote 5), free ones included, as Section 5 counts them.
4. **Truth** (simulated 2-D scenes): the detector's own features against each ring's
   true discontinuities (:func:`own_truth`).

The run computes; it draws nothing and writes nothing.  Randomness: the ``random``
control of frame ``i`` draws from ``[seed, 2000, i]`` (as every run has), the
protocol from ``[seed, 3000]`` (:func:`gradedge.experiments.scoring.protocol.score`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

import gradedge as ge
from gradedge.experiments.scoring import protocol
from gradedge.experiments.scoring.features import features_from_events, free_features
from gradedge.experiments.scoring.window import detector_kwargs

__all__ = ["ProtocolSettings", "FrameFeatures", "RunResult", "ProtocolRun", "run", "PROTOCOL_VERSION", "frame_features", "own_truth",
           "window_views", "PROTOCOL_STREAM", "TRUTH_CREASE_DEG", "TRUTH_CURVE_DEG"]

#: The protocol's rules, as ``metrics.json``'s ``repeatability.protocol_version`` says and a
#: golden file records (a golden of other rules is another experiment): 1 the first; 2
#: visibility at a simulated sample's hit and a place another pose sees only as a free
#: edge not visible from it; 3 ties in strength in a fixed pseudo-random order of sample
#: index (:func:`~gradedge.experiments.scoring.protocol.strength_order`), not by index.
PROTOCOL_VERSION = 3
#: The protocol's random stream: ``default_rng([seed, PROTOCOL_STREAM, ...])``.
PROTOCOL_STREAM = 3000
#: The crease angle of the headline truth (deg), fixed for every run: the angle a mesh
#: object's truth creases are taken at (``scenes.meshes.CREASE_DEG``).
TRUTH_CREASE_DEG = 30.0
#: The crease angles of the truth curve (deg).
TRUTH_CURVE_DEG = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0)


@dataclass(frozen=True)
class ProtocolSettings:
    """What a run is scored with; lengths in m.

    Attributes
    ----------
    eps_m : tuple of float
        Matching radii of the table (:data:`protocol.EPS_M`).
    counts : tuple of int or None
        Features per scan of the table (:data:`protocol.COUNTS`; None: all).
    draws : int
        Chance draws per window and cell.
    bootstrap : int
        Bootstrap resamples of the windows.
    paper_radius_m : float
        The paper's association radius (footnote 5) for the reproduction line.
    truth_tolerance_m : float
        How far a feature may lie from a true discontinuity and match it.
    """

    eps_m: tuple = protocol.EPS_M
    counts: tuple = protocol.COUNTS
    draws: int = protocol.DRAWS
    bootstrap: int = protocol.BOOTSTRAP
    paper_radius_m: float = 1.0
    truth_tolerance_m: float = 0.3


@dataclass(frozen=True, eq=False)
class FrameFeatures:
    """A frame's features, all rings together (sample indices into ``frame.points``)."""

    frame: object
    index: np.ndarray       # (m,) int
    event_index: np.ndarray  # (m,) int: the sample where each was noted (its ring's index, offset)
    kind: np.ndarray        # (m,) str
    strength: np.ndarray    # (m,) float
    free: np.ndarray        # (m,) bool
    places: np.ndarray | None = None  # (m, d) where each lies, when not on its sample (a degraded oracle)
    candidates: np.ndarray | None = None  # (n,) bool, sources.frames.sample_candidates of the frame, if known

    @property
    def points(self) -> np.ndarray:
        return self.frame.points[self.index] if self.places is None else self.places

    @property
    def own(self) -> np.ndarray:
        return ~self.free


def frame_features(frame, detector, seed: int, side: str = "near", gaps: bool = True) -> FrameFeatures:
    """Detect every ring of ``frame`` and place its features (module docstring, 1), on
    ``side`` of each jump, edges against no return counted or not (``gaps``: the run's
    ``[features]``)."""
    idx, ev_idx, kinds, strength, free, candidates = [], [], [], [], [], []
    for k, scan in enumerate(frame.rings):
        kw = detector_kwargs(detector, seed, frame.index)
        if k and "seed" in kw and "seed" not in detector.params:
            kw["seed"] = list(kw["seed"]) + [k]  # each ring a stream of its own (ring 0 as a 2-D scan's)
        det = ge.detect_scan(scan, detector=detector.name, **kw)
        f = features_from_events(scan, det, side, gaps)  # its D is the event's strength (NaN for gaps)
        null = free_features(scan, side, gaps).index
        off = int(frame.ring_starts[k])
        idx.append(f.index + off)
        ev_idx.append(f.event_index + off)
        kinds.append(f.kind)
        strength.append(np.asarray(f.D, dtype=np.float64))
        free.append(np.isin(f.index, null))
        ring = scan.valid.copy()
        ring[null] = False  # sample_candidates, from the null detector's run made here already
        candidates.append(ring)
    return FrameFeatures(frame, np.concatenate(idx).astype(np.int64), np.concatenate(ev_idx).astype(np.int64),
                         np.concatenate(kinds), np.concatenate(strength), np.concatenate(free),
                         candidates=np.concatenate(candidates))


#: How near one of scan j's free edges (a return beside no return) a place of scan i may
#: lie and still count as seen by pose j (m): nearer, pose j sees the place only as an
#: edge against the sky or the range limit, which the protocol never scores, so no own
#: feature of j could match it there.  The headline's ε.
FREE_EDGE_RADIUS_M = 0.2


def _views(features: list, visible: list) -> list:
    """The window's :class:`protocol.ScanView`, one per frame; a place that pose j sees
    only as a free edge (within :data:`FREE_EDGE_RADIUS_M` of one of scan j's free-edge
    samples) counts as not visible from j.  Without this an oracle lost every place one
    pose sees against a farther surface and another against the sky (a wall end, a rock
    top): 0.73 on paper_outdoor against 0.89 on built_up."""
    from gradedge.experiments.sources.frames import sample_candidates

    cands = [sample_candidates(ff.frame) if ff.candidates is None else ff.candidates for ff in features]
    free_pts = []
    for ff, c in zip(features, cands):
        f = ff.frame
        free = f.valid & ~c & np.all(np.isfinite(f.points), axis=1)
        free_pts.append(f.points[free])
    out = []
    for i, (ff, vis, c) in enumerate(zip(features, visible, cands)):
        f = ff.frame
        vis = vis.copy()
        for j, pts in enumerate(free_pts):
            if j == i or not len(pts):
                continue
            seen = np.flatnonzero(vis[j])
            vis[j, seen[_near_any(f.points[seen], pts, FREE_EDGE_RADIUS_M)]] = False
        out.append(protocol.ScanView(f.points, c, vis, ff.index, ff.strength, ff.free, f.pose, ff.places))
    return out


def window_views(window, detector, seed: int, side: str = "near", gaps: bool = True) -> tuple[list, list]:
    """``(features, views)`` of one window (a :class:`~gradedge.experiments.sources.frames.Window`):
    each frame's :class:`FrameFeatures` (:func:`frame_features`, or ``detector.features``
    of a detector that places its own, the oracle) and the protocol's
    :class:`~gradedge.experiments.scoring.protocol.ScanView` of each (:func:`_views`)."""
    ffs = [detector.features(f, seed) if hasattr(detector, "features") else
           frame_features(f, detector, seed, side, gaps) for f in window.frames]
    return ffs, _views(ffs, window.visible)


def _near_any(points: np.ndarray, others: np.ndarray, radius: float) -> np.ndarray:
    """(n,) bool: which of ``points`` (n, d) lie within ``radius`` of one of ``others``
    (k, d).  A grid of ``radius`` cells picks the few points with another in a
    neighbouring cell, and only those get their distances computed: a 3-D sweep has
    ~30,000 samples, and its free edges hundreds."""
    n, d = points.shape
    out = np.zeros(n, dtype=bool)
    if n == 0 or len(others) == 0:
        return out
    cell = np.floor(points / radius).astype(np.int64)
    mine = np.floor(others / radius).astype(np.int64)
    # cells as one int64 key each (coordinates offset to be non-negative, 2**20 cells a side)
    lo = np.minimum(cell.min(axis=0), mine.min(axis=0)) - 1
    span = np.int64(1 << 20)

    def key(c):
        c = c - lo
        k = np.zeros(len(c), dtype=np.int64)
        for a in range(d):
            k = k * span + c[:, a]
        return k

    if np.any(np.maximum(cell.max(axis=0), mine.max(axis=0)) - lo + 1 >= span):  # a huge scene: exact, in chunks
        candidate = np.ones(n, dtype=bool)
    else:
        # the others' cells and their neighbours (k · 3^d keys), then one lookup per point
        offsets = np.array(np.meshgrid(*[[-1, 0, 1]] * d, indexing="ij")).reshape(d, -1).T
        near = np.unique(key((mine[:, None, :] + offsets[None, :, :]).reshape(-1, d)))
        candidate = np.isin(key(cell), near)
    idx = np.flatnonzero(candidate)
    r2 = radius * radius
    for a in range(0, idx.size, 4096):  # bounded memory: (4096, k) distances at a time
        s = idx[a:a + 4096]
        d2 = np.sum((points[s, None, :] - others[None, :, :]) ** 2, axis=2)
        out[s] = np.any(d2 <= r2, axis=1)
    return out


def own_prf(features: list, tolerance: float, crease_deg: float) -> dict:
    """``{"precision", "recall", "f1"}`` of the own features against the own truth at
    ``crease_deg``: :func:`own_truth`'s headline numbers alone (the truth curve's points),
    without its splits, distances and free edges."""
    from gradedge.experiments.scoring.truth_curve import coarser_truth
    from gradedge.experiments.scoring.truth_match import match_to_truth, prf

    n_f = n_t = matched = 0
    for ff in features:
        t = coarser_truth(ff.frame.truth[0], crease_deg)
        t = t.select((t.side != "far") & (t.kind != "sky"))
        m = match_to_truth(ff.points[ff.own], t.point, tolerance)
        n_f, n_t, matched = n_f + int(ff.own.sum()), n_t + len(t), matched + m.matched
    return prf(matched, n_f, n_t)


def own_truth(features: list, tolerance: float, crease_deg: float = TRUTH_CREASE_DEG) -> dict:
    """The detector's own features against the true discontinuities of their scans.

    Per frame of a 2-D simulated scene: the truth at ``crease_deg``, jumps on their
    near side (the side features are placed on), split into the *own* classes
    (``jump``, ``crease``) and ``free_edge`` (a return against no return: the sky, the
    sensor's range).  Own features are matched one to one within ``tolerance`` with the
    own truth (:func:`gradedge.experiments.scoring.truth_match.match_to_truth`); free
    features with the free edges, reported apart.  Returns precision, recall and F1 of
    each, by truth class and by object class, and of the matched own features the
    localisation error (m: mean and median distance to their true point) and the
    on-line delay (samples from the true edge to the sample where the event was
    noted: mean, median, max).
    """
    from gradedge.experiments.scoring.truth_curve import coarser_truth
    from gradedge.experiments.scoring.truth_match import match_to_truth, prf

    tallies = {"own": {"n_features": 0, "n_truth": 0, "matched": 0},
               "free_edge": {"n_features": 0, "n_truth": 0, "matched": 0}}
    by_kind: dict = {}
    by_class: dict = {}
    dist, delay = [], []
    for ff in features:
        t = coarser_truth(ff.frame.truth[0], crease_deg)
        t = t.select(t.side != "far")
        sky = t.kind == "sky"
        own_t, free_t = t.select(~sky), t.select(sky)
        pts = ff.points
        m = match_to_truth(pts[ff.own], own_t.point, tolerance, truth_labels=own_t.kind, truth_classes=own_t.label)
        mf = match_to_truth(pts[ff.free], free_t.point, tolerance)
        for name, match, n_f, n_t in (("own", m, int(ff.own.sum()), len(own_t)),
                                       ("free_edge", mf, int(ff.free.sum()), len(free_t))):
            tallies[name]["n_features"] += n_f
            tallies[name]["n_truth"] += n_t
            tallies[name]["matched"] += match.matched
        for split, into in (("by_label", by_kind), ("by_class", by_class)):
            for key, sub in m.metrics.get(split, {}).items():
                acc = into.setdefault(key, {"n_truth": 0, "matched": 0})
                acc["n_truth"] += int(sub["n_truth"])
                acc["matched"] += int(sub["matched"])
        ok = np.flatnonzero(m.feature_truth >= 0)
        dist.extend(m.distances[ok].tolist())
        ev = ff.event_index[ff.own][ok]
        delay.extend((ev - own_t.index[m.feature_truth[ok]]).tolist())

    def ratios(c):
        return {**c, **prf(c["matched"], c["n_features"], c["n_truth"])}

    def stats(values):
        v = np.asarray(values, dtype=np.float64)
        return None if v.size == 0 else {"mean": float(v.mean()), "median": float(np.median(v)), "max": float(v.max())}

    return {"crease_deg": crease_deg, "tolerance_m": tolerance, **ratios(tallies["own"]),
            "localisation_m": stats(dist), "delay_samples": stats(delay),
            "by_truth_class": {k: {**v, "recall": v["matched"] / v["n_truth"] if v["n_truth"] else None}
                               for k, v in sorted(by_kind.items())},
            "by_object_class": {k: {**v, "recall": v["matched"] / v["n_truth"] if v["n_truth"] else None}
                                for k, v in sorted(by_class.items())},
            "free_edge": ratios(tallies["free_edge"])}


@dataclass(eq=False)
class RunResult:
    """Everything a run computed; :meth:`metrics` is what gets saved."""

    source: object
    detector: object
    settings: ProtocolSettings
    seed: int
    features: list          # per window, a list of FrameFeatures
    score: protocol.ProtocolScore
    paper_count: dict
    truth: dict | None
    timings: dict = field(default_factory=dict)

    def metrics(self) -> dict:
        """The JSON-ready summary (no timings: the same config gives the same bytes)."""
        per_scan = [len(ff.index) for w in self.features for ff in w]
        own = [int(ff.own.sum()) for w in self.features for ff in w]
        table = []
        for r in self.score.rows:
            table.append({k: r[k] for k in ("eps_m", "count", "rate", "chance", "chance_uniform", "chance_rotated",
                                            "chance_ci95", "kappa", "kappa_ci95", "p_value", "pairs",
                                            "features_per_scan", "scans_below_count", "interval_unit")}
                         | ({"note": r["note"]} if "note" in r else {}))
        from gradedge.experiments.scoring.separation import by_separation

        headline = self.score.headline()  # None: its cell not in the table
        separation = None if headline is None else by_separation(self.score, headline["eps_m"], headline["count"],
                                                                 headline["chance"])
        windows = None
        if headline is not None:  # what a paired difference of two saved runs needs (gradedge report)
            parts = protocol.window_parts(self.score.cells[(headline["eps_m"], headline["count"])])
            windows = {k: [None if not np.isfinite(v) else float(v) for v in part]
                       for k, part in zip(("rate", "chance_uniform", "chance_rotated"), parts)}
        return {
            "source": {"kind": self.source.kind, "name": self.source.name, "dimension": self.source.dimension},
            "detector": self.detector.name,
            "detector_config": self.detector.kwargs(),
            "seed": self.seed,
            "n_windows": len(self.features),
            "features_per_scan": float(np.mean(per_scan)) if per_scan else 0.0,
            "own_features_per_scan": float(np.mean(own)) if own else 0.0,
            "repeatability": {"protocol_version": PROTOCOL_VERSION, "headline": headline, "table": table,
                              "by_separation": separation, "headline_windows": windows},
            "paper_count": self.paper_count,
            "truth": {"own": self.truth} if self.truth is not None else None,
        }


def _paper_count(window_features: list, radius: float) -> dict:
    from gradedge.experiments.scoring.association import associate

    a = associate([ff.points for ff in window_features], radius)
    return {"radius_m": radius, "poses": len(window_features), "found_from_all_poses": int(a.repeated_all),
            "label": "reproduction of Section 5: features of window 0 found from all its poses within the paper's "
                     "1 m (free edges included, as the paper counts them); not a score"}


class ProtocolRun:
    """:func:`run` window by window: :meth:`add` each window of a source as it comes (its
    cells of the table scored then; its views then go, but while the stream holds them
    for an undecided count), then :meth:`finish` (what
    :func:`gradedge.experiments.pipeline.experiment.run_experiment` does, beside the
    paper's scorer, on the same windows).  :attr:`features` keeps each window's
    :class:`FrameFeatures` with ``frame`` None and ``places`` their points, but for a 2-D
    scene's, whose truth :meth:`finish` scores from their frames."""

    def __init__(self, source, detector, settings: ProtocolSettings | None = None, seed: int = 0,
                 side: str = "near", gaps: bool = True):
        self.source, self.detector, self.seed, self.side, self.gaps = source, detector, seed, side, gaps
        self.settings = ProtocolSettings() if settings is None else settings
        self.features = []
        self.timings = {"detect_s": 0.0, "score_s": 0.0}
        self._table = None  # the table, scored as the windows come (the first add starts it)

    def add(self, window) -> None:
        """Detect and place ``window``'s features and score its cells of the table
        (:class:`~gradedge.experiments.scoring.protocol_stream.TableStream`, which holds its
        views only while a count's cells there are undecided); its frames are not kept,
        but for a 2-D scene's (their truth is scored at the end)."""
        from gradedge.experiments.scoring.protocol_stream import TableStream

        t1 = time.perf_counter()
        ffs, views = window_views(window, self.detector, self.seed, self.side, self.gaps)
        t2 = time.perf_counter()
        if self._table is None:
            s = self.settings
            self._table = TableStream([self.seed, PROTOCOL_STREAM], s.eps_m, s.counts, s.draws, s.bootstrap)
        try:
            self._table.add(views)
        except BaseException:
            self.close()
            raise
        del views
        if not self._scores_truth:
            # what the result reads of a frame is its features' places: the scans can go
            ffs = [dataclasses.replace(ff, frame=None, places=ff.points, candidates=None) for ff in ffs]
        self.features.append(ffs)
        self.timings["detect_s"] += t2 - t1
        self.timings["score_s"] += time.perf_counter() - t2

    @property
    def _scores_truth(self) -> bool:
        """A 2-D scene's run: its features' truth is scored at the end, from their frames."""
        return self.source is not None and self.source.kind == "scene" and self.source.dimension == 2

    def close(self) -> None:
        """End the table's matching thread (idempotent; :meth:`finish` ends it too): a run
        that stops before :meth:`finish` (an error, an interrupt) calls this."""
        if self._table is not None:
            self._table.close()

    def finish(self, score: protocol.ProtocolScore | None = None) -> RunResult:
        """The run's result; ``score``: its table computed elsewhere from the same windows'
        views (:mod:`gradedge.experiments.pipeline.window_tasks`, on a cluster, with
        :attr:`features` appended there), else scored here from :attr:`views`."""
        settings, seed, features = self.settings, self.seed, self.features
        t1 = time.perf_counter()
        if score is None:
            if self._table is None:
                raise ValueError("no windows to score")
            score = self._table.finish()
        truth = None
        if self._scores_truth:
            every = [ff for w in features for ff in w]
            truth = own_truth(every, settings.truth_tolerance_m)
            truth["curve"] = [{"crease_deg": c, **own_prf(every, settings.truth_tolerance_m, c)}
                              for c in TRUTH_CURVE_DEG]
        self.timings["score_s"] += time.perf_counter() - t1
        return RunResult(self.source, self.detector, settings, seed, features, score,
                         _paper_count(features[0], settings.paper_radius_m), truth, self.timings)


def run(source, detector, settings: ProtocolSettings | None = None, seed: int = 0, progress=None) -> RunResult:
    """Run ``detector`` (a :class:`~gradedge.experiments.config.DetectorConfig`) over every
    window of ``source`` and score it (module docstring).  ``progress(n)`` (optional) is
    called once per window."""
    t0 = time.perf_counter()
    pr = ProtocolRun(source, detector, settings, seed)
    try:
        for window in source.windows():
            pr.add(window)
            if progress is not None:
                progress(1)
        pr.timings["frames_s"] = time.perf_counter() - t0 - pr.timings["detect_s"] - pr.timings["score_s"]
        return pr.finish()
    finally:
        pr.close()
