"""Do the detectors behave on the twin as on the real scans?  Features, matches, κ, the ranking.

Per detector, on the held-out scans and the twin's scans at the same poses:

* ``features_per_scan_real`` / ``_sim`` — every feature the detector places
  (:func:`gradedge.experiments.scoring.features.features_from_events`, breaks on their
  occluding side), free edges included, as the issue counts them; ``own_...`` without the
  free edges;
* ``match_rate_real_in_sim`` — the share of real features with a twin feature within
  :data:`MATCH_BEAMS` beams of the same scan, and ``match_rate_sim_in_real`` the reverse;
  ``match_rate_own_...`` the same for the detector's own features alone (free edges apart,
  as the protocol scores them: a free edge lies where the sensor happened to return
  nothing, which the twin draws at random);
* ``kappa_real`` / ``kappa_sim`` with their intervals — the protocol's headline
  (:func:`gradedge.experiments.pipeline.run.run`) on the real half read as a log
  (:class:`~gradedge.experiments.sources.frames.LogSource`) and on the twin's scans
  written as the same log with the same poses, so that both are cut into the same
  windows and seen the same way;
* a **real-vs-real floor** of the match rates (:func:`feature_floor`): each held-out
  scan against the nearest build scan re-rendered from its pose
  (:func:`gradedge.experiments.twin.gap.rendered_pairs`), on the own features such a
  render can check, beside the twin's rates on the same features: what the real sensor
  itself reproduces across a small move (not a bound on the twin, which has no such
  move);
* which part of the twin's sensor model the match rates come from
  (:func:`sensor_ablation`: the map alone, then noise, dropouts, mixed returns);
* ``kendall_tau`` of the detectors' κ ranking sim against real, its interval from
  :data:`TAU_DRAWS` draws of each κ within its own interval (normal, independent).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

import gradedge as ge

__all__ = ["DETECTORS", "MATCH_BEAMS", "TAU_DRAWS", "ABLATION", "scan_features", "away_from", "feature_gap", "feature_floor",
           "sensor_ablation", "protocol_gap", "kendall"]

DETECTORS = ("gradient", "range_jump", "breakpoint", "planar")
MATCH_BEAMS = 2
TAU_DRAWS = 2000
#: The random stream of the tau interval: ``default_rng([seed, TAU_STREAM])``.
TAU_STREAM = 4000


def scan_features(scans, ranges: np.ndarray, detector, seed: int = 0) -> list:
    """Per scan of ``scans`` (a LogScans) with ``ranges`` ((N, n)) in its place: (index, free) of its features."""
    from gradedge.experiments.scoring.features import features_from_events, free_features
    from gradedge.experiments.scoring.window import detector_kwargs

    out = []
    for k in range(len(scans)):
        scan = scans.scan(k, ranges[k])
        det = ge.detect_scan(scan, detector=detector.name, **detector_kwargs(detector, seed, k))
        f = features_from_events(scan, det, "near", True)
        free = np.isin(f.index, free_features(scan, "near", True).index)
        out.append((np.asarray(f.index, dtype=np.int64), free))
    return out


def _match_share(a: list, b: list) -> float | None:
    """Share of the features of ``a`` with one of ``b`` (same scan) within MATCH_BEAMS beams."""
    hit = total = 0
    for (ia, _), (ib, _) in zip(a, b):
        total += ia.size
        if ia.size and ib.size:
            sb = np.sort(ib)
            pos = np.searchsorted(sb, ia)
            left = sb[np.clip(pos - 1, 0, sb.size - 1)]
            right = sb[np.clip(pos, 0, sb.size - 1)]
            hit += int(np.sum(np.minimum(np.abs(ia - left), np.abs(ia - right)) <= MATCH_BEAMS))
    return hit / total if total else None


def away_from(features: list, beams: np.ndarray) -> list:
    """The (index, free) of each scan k farther than MATCH_BEAMS beams from every beam of
    ``beams[k]`` ((N, n) bool): e.g. the features a person's edges do not explain."""
    return _covered(features, ~np.asarray(beams, dtype=bool))


def feature_gap(scans, real: np.ndarray, sim: np.ndarray, names=DETECTORS, seed: int = 0,
                dynamic: np.ndarray | None = None) -> dict:
    """Features per scan and match rates of each detector, real against the twin (module
    docstring); with ``dynamic`` ((N, n) bool: the test half's dynamic beams,
    :func:`gradedge.experiments.twin.gap.dynamic_beams`), the match rates again under
    ``away_from_dynamic`` on the features of either side farther than MATCH_BEAMS beams
    from a dynamic beam (a person's edges are real features a static map cannot have)."""
    from gradedge.experiments.config import DetectorConfig

    out = {}
    for name in names:
        d = DetectorConfig(name=name)
        fr, fs = scan_features(scans, real, d, seed), scan_features(scans, sim, d, seed)
        per_r = float(np.mean([i.size for i, _ in fr]))
        per_s = float(np.mean([i.size for i, _ in fs]))
        out[name] = {"features_per_scan_real": per_r, "features_per_scan_sim": per_s,
                     "features_ratio_sim_to_real": per_s / per_r if per_r else None,
                     "own_features_per_scan_real": float(np.mean([int((~f).sum()) for _, f in fr])),
                     "own_features_per_scan_sim": float(np.mean([int((~f).sum()) for _, f in fs])),
                     "match_rate_real_in_sim": _match_share(fr, fs), "match_rate_sim_in_real": _match_share(fs, fr),
                     # the detector's own features alone (free edges apart, as the protocol scores them): a
                     # free edge sits where the sensor happened to return nothing, which the twin draws at random
                     "match_rate_own_real_in_sim": _match_share(_own(fr), fs),
                     "match_rate_own_sim_in_real": _match_share(_own(fs), fr)}
        if dynamic is not None:
            ar, as_ = away_from(fr, dynamic), away_from(fs, dynamic)
            kept, total = sum(i.size for i, _ in ar), sum(i.size for i, _ in fr)
            out[name]["away_from_dynamic"] = {
                "match_rate_real_in_sim": _match_share(ar, fs), "match_rate_sim_in_real": _match_share(as_, fr),
                "real_features_left_out": 1.0 - kept / total if total else None}
    return out


def _covered(features: list, covered: np.ndarray) -> list:
    """The (index, free) of each scan k whose beams within MATCH_BEAMS all lie in ``covered[k]``."""
    out = []
    n = covered.shape[1]
    for k, (i, f) in enumerate(features):
        lo, hi = np.clip(i - MATCH_BEAMS, 0, n - 1), np.clip(i + MATCH_BEAMS, 0, n - 1)
        c = np.concatenate([[0], np.cumsum(~covered[k])])  # uncovered beams before each beam
        keep = (c[hi + 1] - c[lo]) == 0
        out.append((i[keep], f[keep]))
    return out


def feature_floor(scans, pairs: list, sim: np.ndarray, names=("range_jump", "gradient"), seed: int = 0) -> dict:
    """A real-vs-real floor of the match rates on ``pairs``
    (:func:`gradedge.experiments.twin.gap.rendered_pairs` of the held-out ``scans``
    against the build half), for the features a render can check: per detector, the
    share of its own features on a held-out real scan found within MATCH_BEAMS beams
    among the own features of the build scan re-rendered from that scan's pose
    (``real_vs_real``, both ways), and the same shares against the twin's scan ``sim`` at
    that pose (``twin_on_same_scans``, on the same features).

    The render is the surface the build scan's returns trace, and where a beam meets
    none of its segments (beside a jump, which no segment crosses) the nearest return
    within half an increment (:func:`gradedge.experiments.twin.gap.render`).  Own
    features only (free edges apart): a beam that still meets nothing is a hole in the
    render, whose edges would be free edges of nothing real.  A feature is *counted*
    only where its beams within MATCH_BEAMS are all covered — the render has a return
    there, or the real scan has none either — and is matched against every own feature
    of the other scan; ``features_checked_share`` says what share of the real scans'
    own features that leaves, since the rest (beside an edge the other viewpoint does
    not see, or a hole of the render) are not read here at all."""
    from gradedge.experiments.config import DetectorConfig

    if not pairs:
        return {"scans": 0, "note": "no test scan has a build scan near enough"}
    rows = np.array([p[0] for p in pairs], dtype=np.int64)
    sub = scans.subset(rows)
    surface, points = np.stack([p[4] for p in pairs]), np.stack([p[3] for p in pairs])
    rendered = np.where(np.isfinite(surface), surface, points)  # the surface, else the nearest return
    covered = np.isfinite(rendered) | ~np.isfinite(sub.ranges)
    rendered = np.where(np.isfinite(rendered), rendered, np.inf)  # a beam nothing lands on: no return
    out = {"scans": int(rows.size), "match_beams": MATCH_BEAMS,
           "beams_covered": float(np.mean(covered)), "detectors": {}}
    for name in names:
        d = DetectorConfig(name=name)
        real, floor, twin = (_own(scan_features(sub, r, d, seed)) for r in (sub.ranges, rendered, sim[rows]))
        checked = {k: _covered(v, covered) for k, v in (("real", real), ("floor", floor), ("twin", twin))}
        n_real = sum(i.size for i, _ in real)
        out["detectors"][name] = {
            "features_per_scan_real": float(np.mean([i.size for i, _ in checked["real"]])),
            "features_checked_share": sum(i.size for i, _ in checked["real"]) / n_real if n_real else None,
            "real_vs_real": {"match_rate_real_in_rendered": _match_share(checked["real"], floor),
                             "match_rate_rendered_in_real": _match_share(checked["floor"], real)},
            "twin_on_same_scans": {"match_rate_real_in_sim": _match_share(checked["real"], twin),
                                   "match_rate_sim_in_real": _match_share(checked["twin"], real)}}
    return out


#: The twin's sensor model built up part by part (:func:`sensor_ablation`).
ABLATION = ("map only", "map + noise", "map + noise + dropouts", "the twin")
#: The random stream of the twin's second draw (:func:`sensor_ablation`'s ``twin_against_itself``):
#: scan k of it from ``default_rng([seed, AGAIN_STREAM, k])``.
AGAIN_STREAM = 4100


def sensor_ablation(twin, names=("range_jump", "gradient"), seed: int = 0) -> dict:
    """Which part of the twin's sensor model its match rates come from: per detector and
    step of :data:`ABLATION` — the map's noise-free ranges, then σ(r) noise with its tail,
    then the dropouts, then the mixed returns (the twin itself) — the features a scan
    and the match rates both ways (all features, and the own ones) against the held-out
    real scans.  A rate that moves little from the map alone is the map's (the
    geometry); one that falls as noise comes in is set by features the noise places,
    which no twin reproduces sample for sample (nor does the real sensor from scan to
    scan).  ``twin``: a :class:`gradedge.experiments.twin.build.Twin`; each step draws
    from the seed the twin's own scans draw from.

    ``twin_against_itself``: the twin's scans against a second draw of the same twin
    (its noise, dropouts and mixed returns drawn again, :data:`AGAIN_STREAM`; the same
    map, the same poses), the same rates both ways: how far the detector's features
    repeat under the fitted sensor alone, with the geometry and the pose the same — what
    a twin whose map and poses were exact could at best reach against real scans, if the
    fitted sensor is the real one (a rate below a target there puts the target out of
    reach of any twin of this sensor)."""
    from gradedge.experiments.config import DetectorConfig
    from gradedge.experiments.twin import fit

    test, cast = twin.test, twin.test_cast
    none = np.zeros_like(twin.p_drop)
    variants = {"map only": np.where(np.isfinite(cast.ranges) & (cast.ranges <= test.range_max), cast.ranges, np.inf),
                "map + noise": fit.simulate(cast, twin.noise, none, test.range_max, seed),
                "map + noise + dropouts": fit.simulate(cast, twin.noise, twin.p_drop, test.range_max, seed),
                "the twin": twin.test_sim}
    again = fit.simulate(cast, twin.noise, twin.p_drop, test.range_max, seed, mixed_rate=twin.mixed.get("rate", 0.0),
                         stream=(AGAIN_STREAM,))
    out = {}
    for name in names:
        d = DetectorConfig(name=name)
        real = scan_features(test, test.ranges, d, seed)
        rows = {step: _rates(real, scan_features(test, variants[step], d, seed)) for step in ABLATION}
        itself = _rates(scan_features(test, twin.test_sim, d, seed), scan_features(test, again, d, seed))
        out[name] = {"features_per_scan_real": float(np.mean([i.size for i, _ in real])), "steps": rows,
                     "twin_against_itself": {k.replace("real", "twin").replace("sim", "again"): v
                                             for k, v in itself.items()}}
    return out


def _rates(real: list, sim: list) -> dict:
    """The features a scan of ``sim`` and the match rates both ways, all features and own ones."""
    return {"features_per_scan_sim": float(np.mean([i.size for i, _ in sim])),
            "match_rate_real_in_sim": _match_share(real, sim),
            "match_rate_sim_in_real": _match_share(sim, real),
            "match_rate_own_real_in_sim": _match_share(_own(real), sim),
            "match_rate_own_sim_in_real": _match_share(_own(sim), real)}


def _own(features: list) -> list:
    """The (index, free) of each scan with its free edges left out."""
    return [(i[~f], f[~f]) for i, f in features]


def protocol_gap(scans, real: np.ndarray, sim: np.ndarray, names=DETECTORS, settings=None, windows=None,
                 seed: int = 0) -> dict:
    """κ of each detector on the real half and on the twin (module docstring), and the ranking's τ."""
    import gradedge.io as gio
    from gradedge.experiments.config import DetectorConfig
    from gradedge.experiments.pipeline.run import ProtocolSettings, run
    from gradedge.experiments.sources.frames import LogSource
    from gradedge.experiments.sources.log_config import ReadOptions

    settings = ProtocolSettings() if settings is None else settings
    read = ReadOptions(range_sigma=scans.variance)
    out = {"protocol": {"eps_m": list(settings.eps_m), "counts": [c for c in settings.counts],
                        "draws": settings.draws, "bootstrap": settings.bootstrap,
                        "source": "the held-out scans as a CARMEN log, and the twin's scans at the same poses"},
           "detectors": {}}
    with tempfile.TemporaryDirectory(prefix="gradedge-twin-") as tmp:
        paths = {}
        for half, ranges in (("real", real), ("sim", sim)):
            paths[half] = Path(tmp) / f"{half}.log"
            gio.write_carmen(paths[half], [scans.scan(k, ranges[k]) for k in range(len(scans))],
                             no_return_code=scans.range_max)
        for name in names:
            row = {}
            for half in ("real", "sim"):
                res = run(LogSource(paths[half], read, windows), DetectorConfig(name=name), settings, seed)
                h = res.score.headline()
                if h is None:  # the headline cell not in the table: the first one
                    h = res.score.rows[0]
                row[f"kappa_{half}"] = _num(h["kappa"])
                ci = h["kappa_ci95"]  # None: too few windows for an interval
                row[f"kappa_{half}_ci95"] = None if ci is None else [_num(v) for v in ci]
                row[f"windows_{half}"] = len(res.features)
            row["eps_m"], row["count"] = h["eps_m"], h["count"]
            out["detectors"][name] = row
    out.update(kendall(out["detectors"], seed))
    return out


def _num(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def kendall(rows: dict, seed: int = 0) -> dict:
    """τ between the detectors' κ sim and real, and its interval (module docstring)."""
    from scipy.stats import kendalltau

    names = [n for n, r in rows.items() if r["kappa_real"] is not None and r["kappa_sim"] is not None]
    if len(names) < 2:
        return {"kendall_tau": None, "kendall_tau_ci95": None}
    ks = np.array([rows[n]["kappa_sim"] for n in names])
    kr = np.array([rows[n]["kappa_real"] for n in names])
    tau = kendalltau(ks, kr).statistic

    def spread(n, half):
        lo, hi = rows[n][f"kappa_{half}_ci95"] or (None, None)
        return 0.0 if lo is None or hi is None else (hi - lo) / (2 * 1.959964)

    ss = np.array([spread(n, "sim") for n in names])
    sr = np.array([spread(n, "real") for n in names])
    rng = np.random.default_rng([seed, TAU_STREAM])
    taus = []
    for _ in range(TAU_DRAWS):
        t = kendalltau(ks + ss * rng.standard_normal(ks.size), kr + sr * rng.standard_normal(kr.size)).statistic
        taus.append(0.0 if not math.isfinite(t) else t)
    return {"kendall_tau": _num(tau) if math.isfinite(tau) else None,
            "kendall_tau_ci95": [float(np.percentile(taus, 2.5)), float(np.percentile(taus, 97.5))],
            "kendall_tau_interval": f"{TAU_DRAWS} draws of each kappa, normal within its own 95 % interval, "
                                    f"independent",
            "ranking_real": sorted(names, key=lambda n: -rows[n]["kappa_real"]),
            "ranking_sim": sorted(names, key=lambda n: -rows[n]["kappa_sim"])}
