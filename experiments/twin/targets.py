"""The targets a twin is measured against, and where each gap comes from.

``targets(report)`` gives ``twin.json``'s ``targets`` table from the run's numbers: the
command writes it (:mod:`gradedge.experiments.cli.cmd_twin`), and the report recomputes
it from a saved file (:mod:`gradedge.experiments.tools.twin_report`), so that a "met"
never says other than the value beside it.  :func:`check_twin` refuses a saved file
whose numbers no twin run can give.
"""

from __future__ import annotations

import math

__all__ = ["TARGETS", "FEATURES_TOLERANCE", "MATCH_TARGET", "MATCH_DETECTORS", "targets", "lookup", "check_twin"]

#: The issue's targets on the shared log: key -> (comparison, value).
TARGETS = {"range_residual_median_m": ("<=", 0.025), "range_residual_p90_m": ("<=", 0.20),
           "dropout_auc": (">=", 0.85)}
#: Features per scan within this share of the real ones; match rates at least this, both ways.
FEATURES_TOLERANCE = 0.10
MATCH_TARGET = 0.85
MATCH_DETECTORS = ("range_jump", "gradient")


def _p90_breakdown(report: dict) -> dict:
    """Where the 90th percentile of the range residual comes from: the static world, and
    the dynamic beams no map of it can have (twin.json's own numbers, gathered)."""
    rendered = lookup(report, "floor", "rendered")
    return {"static_beams_p90_m": lookup(report, "range_gap", "static", "p90_m"),
            "dynamic_share_of_returns": lookup(report, "dynamic_beams", "share_of_returns"),
            "dynamic_returns_seen_through_share": lookup(report, "dynamic_beams", "seen_through_by_the_build_half",
                                                 "dynamic_returns"),
            "rendered_floor_p90_m": {"real_vs_real": lookup(rendered, "real_vs_real", "range_residual_p90_m"),
                                     "twin": lookup(rendered, "twin_on_same_beams", "range_residual_p90_m")},
            "rendered_floor_static_p90_m": {
                "real_vs_real": lookup(rendered, "static", "real_vs_real", "range_residual_p90_m"),
                "twin": lookup(rendered, "static", "twin_on_same_beams", "range_residual_p90_m")},
            "at_registered_poses_p90_m": lookup(report, "range_gap", "at_registered_poses", "range_residual_p90_m")}


def _match_breakdown(report: dict, name: str) -> dict:
    """What the match rates of ``name`` read against: away from the dynamic beams, the
    twin against itself (its own noise), the real sensor across a small move, and the
    held-out scans at their registered poses (both ways each)."""
    def pair(row, a="match_rate_real_in_sim", b="match_rate_sim_in_real"):
        return None if row is None else [row.get(a), row.get(b)]

    return {"away_from_dynamic": pair(lookup(report, "detectors", name, "away_from_dynamic")),
            "real_features_near_dynamic_share": lookup(report, "detectors", name, "away_from_dynamic",
                                               "real_features_left_out"),
            "twin_against_itself": pair(lookup(report, "match_ablation", name, "twin_against_itself"),
                                        "match_rate_twin_in_again", "match_rate_again_in_twin"),
            "real_vs_real_across_a_small_move": pair(
                lookup(report, "floor", "rendered", "detectors", "detectors", name, "real_vs_real"),
                "match_rate_real_in_rendered", "match_rate_rendered_in_real"),
            "at_registered_poses": pair(lookup(report, "range_gap", "at_registered_poses", "detectors", name))}


def targets(report: dict) -> dict:
    """``twin.json``'s ``targets``: each target of the issue with its value in ``report``
    (a twin run's report, or a saved ``twin.json``), whether it is met, and for the
    range p90 and the match rates the numbers that say where their gap comes from."""
    out = {}
    for key, (op, goal) in TARGETS.items():
        v = report.get(key)
        out[key] = {"target": f"{op} {goal}", "value": v,
                    "met": None if v is None else bool(v <= goal if op == "<=" else v >= goal)}
    out["range_residual_p90_m"]["breakdown"] = _p90_breakdown(report)
    for name, row in (report.get("detectors") or {}).items():
        ratio = row.get("features_ratio_sim_to_real")
        out[f"{name}.features_per_scan"] = {"target": f"within {FEATURES_TOLERANCE:.0%} of real", "value": ratio,
                                            "met": None if ratio is None else bool(abs(ratio - 1) <= FEATURES_TOLERANCE)}
        if name in MATCH_DETECTORS:
            a, b = row.get("match_rate_real_in_sim"), row.get("match_rate_sim_in_real")
            out[f"{name}.match_rate"] = {"target": f">= {MATCH_TARGET} both ways", "value": [a, b],
                                         "met": None if a is None or b is None else bool(min(a, b) >= MATCH_TARGET),
                                         "breakdown": _match_breakdown(report, name)}
    return out


def lookup(d: dict, *keys):
    """``d[k0][k1]...`` of a saved ``twin.json``, or None where a level is missing or no
    table (a run without the protocol or the registration, a file written by hand)."""
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


#: twin.json's shares (in [0, 1]) and non-negative quantities that the report shows, by key
#: path; a detector's are under ``detectors.<name>``.
SHARES = (("hit_agreement",), ("balanced_hit_accuracy",), ("dropout_auc",), ("mixed_returns", "rate_test_sim"),
          ("mixed_returns", "rate_test_real"))
NON_NEGATIVE = (("gaps_per_scan_sim",), ("gaps_per_scan_real",), ("range_residual_median_m",),
                ("range_residual_p90_m",), ("range_gap", "static", "p90_m"), ("plane_residuals", "ks_statistic"))
DETECTOR_SHARES = ("match_rate_real_in_sim", "match_rate_sim_in_real")
DETECTOR_NON_NEGATIVE = ("features_per_scan_real", "features_per_scan_sim", "features_ratio_sim_to_real")


def check_twin(twin: dict, path) -> None:
    """A ``ValueError`` naming ``path`` and the key when a number the report shows is not
    one a twin run writes: a share outside [0, 1], a negative count or distance, NaN or
    infinity, or text where a number belongs (a key that is absent is shown as "—")."""
    def check(keys, value, lo, hi):
        if value is None:
            return
        where = ".".join(keys)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{path}: {where} must be a number, got {value!r}")
        if not math.isfinite(value) or not lo <= value <= hi:
            span = "in [0, 1]" if hi == 1.0 else ">= 0"
            raise ValueError(f"{path}: {where} must be a finite number {span}, got {value!r}")

    if not isinstance(twin, dict):
        raise ValueError(f"{path}: expected a JSON object (a twin run's twin.json), got {type(twin).__name__}")
    for keys in SHARES:
        check(keys, lookup(twin, *keys), 0.0, 1.0)
    for keys in NON_NEGATIVE:
        check(keys, lookup(twin, *keys), 0.0, math.inf)
    detectors = twin.get("detectors")
    if detectors is not None and not isinstance(detectors, dict):
        raise ValueError(f"{path}: detectors must be a table of detectors, got {type(detectors).__name__}")
    for name, row in (detectors or {}).items():
        if not isinstance(row, dict):
            raise ValueError(f"{path}: detectors.{name} must be a table, got {type(row).__name__}")
        for key in DETECTOR_SHARES:
            check(("detectors", name, key), row.get(key), 0.0, 1.0)
        for key in DETECTOR_NON_NEGATIVE:
            check(("detectors", name, key), row.get(key), 0.0, math.inf)
