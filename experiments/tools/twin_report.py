"""The sim-to-real gap of a twin run as the report's tables (:mod:`gradedge.experiments.tools.report`).

A twin run (``gradedge twin LOG``) writes ``twin.json``
(:func:`gradedge.experiments.cli.cmd_twin.twin_run`) where a repeatability run writes
``metrics.json``; the report shows it as two tables, each gap beside its target and
the real-vs-real floor it reads against:

* the sensor's gaps: returns, dropouts, range residuals (median and 90th percentile,
  and the 90th without the dynamic beams), the plane residuals' KS statistic, the mixed
  returns at jumps;
* the detectors' gaps: features a scan, match rates both ways (and away from the
  dynamic beams; their floor on the features a re-rendered real scan can check), κ real and twin with their intervals,
  and the ranking's Kendall τ.

Only the saved file is read; a key a run does not have is shown as "—".
"""

from __future__ import annotations

from gradedge.experiments.twin.targets import lookup, targets

__all__ = ["GAP_HEADER", "DETECTOR_HEADER", "gap_rows", "detector_rows", "twin_log", "twin_text"]

GAP_HEADER = ["gap (held-out scans)", "twin", "target", "met", "real vs real (floor)"]
DETECTOR_HEADER = ["detector", "features a scan real / sim", "match real→sim, sim→real",
                   "floor: real→render, render→real", "κ real [95 %]", "κ twin [95 %]"]


def _f(v, d=3) -> str:
    v = _num(v)
    return "—" if v is None else f"{v:.{d}f}"




def _met(table: dict, key: str) -> tuple[str, str]:
    """(target, met) of ``key`` in ``table``: :func:`targets` of the file, recomputed from
    its own numbers (never the saved "met", which a hand-edited value would contradict)."""
    t = table.get(key, {})
    met = t.get("met")
    return str(t.get("target", "")), "yes" if met is True else "no" if met is False else "—"


def _num(v):
    """``v`` if a number (not a bool), else None: a file written by hand shows "—", never crashes."""
    return v if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def gap_rows(twin: dict) -> list[list[str]]:
    """The sensor's gaps of ``twin`` (a ``twin.json``), one row each (:data:`GAP_HEADER`)."""
    table = targets(twin)
    rendered = lookup(twin, "floor", "rendered", "real_vs_real")
    rendered = rendered if isinstance(rendered, dict) else {}
    rows = [["hit agreement, balanced accuracy", f"{_f(twin.get('hit_agreement'))}, "
             f"{_f(twin.get('balanced_hit_accuracy'))}", "", "",
             "a twin that never drops: " + ", ".join(_f(lookup(twin, "never_drop_baseline", k))
                                                     for k in ("hit_agreement", "balanced_hit_accuracy"))],
            ["dropout AUC", _f(twin.get("dropout_auc")), *_met(table, "dropout_auc"), ""],
            ["gaps a scan sim / real", f"{_f(twin.get('gaps_per_scan_sim'), 2)} / {_f(twin.get('gaps_per_scan_real'), 2)}",
             "", "", ""]]
    for key, label in (("range_residual_median_m", "range residual median (m)"),
                       ("range_residual_p90_m", "range residual p90 (m)")):
        rows.append([label, _f(twin.get(key)), *_met(table, key), _f(rendered.get(key))])
    # the same without the dynamic beams (people: a static map cannot have them, a real scan a
    # moment apart does): where the p90's gap comes from
    rows.append(["range residual p90, dynamic beams left out (m)", _f(lookup(twin, "range_gap", "static", "p90_m")),
                 "", "", _f(lookup(twin, "floor", "rendered", "static", "real_vs_real", "range_residual_p90_m"))])
    rows.append(["KS of plane residuals sim vs real", _f(lookup(twin, "plane_residuals", "ks_statistic"), 2), "", "", ""])
    mixed = twin.get("mixed_returns")
    mixed = mixed if isinstance(mixed, dict) else {}
    rows.append(["mixed returns beside a jump", _f(mixed.get("rate_test_sim")), "", "",
                 "real " + _f(mixed.get("rate_test_real"))])
    return rows


def detector_rows(twin: dict) -> list[list[str]]:
    """The detectors' gaps of ``twin``, one row each (:data:`DETECTOR_HEADER`), then the ranking's τ."""
    table = targets(twin)
    floor = lookup(twin, "floor", "rendered", "detectors", "detectors")
    floor = floor if isinstance(floor, dict) else {}
    rows = []
    detectors = twin.get("detectors")
    for name, d in (detectors if isinstance(detectors, dict) else {}).items():
        if not isinstance(d, dict):
            continue
        fl = lookup(floor, name, "real_vs_real")
        same = lookup(floor, name, "twin_on_same_scans")
        fl, same = (x if isinstance(x, dict) else {} for x in (fl, same))
        # the floor is taken on the features a render can check: the twin's rates on those same
        # features stand beside it, not the overall ones
        fl_text = "—" if not fl else (f"{_f(fl.get('match_rate_real_in_rendered'), 2)}, "
                                      f"{_f(fl.get('match_rate_rendered_in_real'), 2)} (twin on the same features: "
                                      f"{_f(same.get('match_rate_real_in_sim'), 2)}, "
                                      f"{_f(same.get('match_rate_sim_in_real'), 2)})")

        def kappa(which):
            k, ci = _num(d.get(f"kappa_{which}")), d.get(f"kappa_{which}_ci95")
            lo, hi = ci if isinstance(ci, (list, tuple)) and len(ci) == 2 else (None, None)
            windows = _num(d.get(f"windows_{which}"))  # how many windows the interval rests on
            return "—" if k is None else (f"{k:.3f} [{_f(lo)}, {_f(hi)}]"
                                          + ("" if windows is None else f", {int(windows)} windows"))

        # each detector's targets beside its numbers, as the sensor's gaps have theirs
        features = f"{_f(d.get('features_per_scan_real'), 1)} / {_f(d.get('features_per_scan_sim'), 1)}"
        target, met = _met(table, f"{name}.features_per_scan")
        if met != "—":
            features += f" ({target}: {met})"
        match = f"{_f(d.get('match_rate_real_in_sim'), 2)}, {_f(d.get('match_rate_sim_in_real'), 2)}"
        notes = []
        target, met = _met(table, f"{name}.match_rate")
        if met != "—":
            notes.append(f"{target}: {met}")
        away = d.get("away_from_dynamic")
        if isinstance(away, dict):  # a person's edges are real features no static map has
            notes.append(f"away from dynamic beams: {_f(away.get('match_rate_real_in_sim'), 2)}, "
                         f"{_f(away.get('match_rate_sim_in_real'), 2)}")
        if notes:
            match += f" ({'; '.join(notes)})"
        rows.append([name, features, match, fl_text, kappa("real"), kappa("sim")])
    tau, ci = _num(twin.get("kendall_tau")), twin.get("kendall_tau_ci95")
    lo, hi = ci if isinstance(ci, (list, tuple)) and len(ci) == 2 else (None, None)
    if tau is not None:
        rows.append(["ranking (Kendall τ, twin vs real)", "", "", "", f"{tau:.2f} [{_f(lo, 2)}, {_f(hi, 2)}]", ""])
    return rows


def twin_log(twin: dict) -> str:
    """The path of the log ``twin`` was built from, as saved ("?" where it is not)."""
    log = lookup(twin, "log", "path")
    return str(log) if log is not None else "?"


def twin_text(name: str, twin: dict) -> str:
    """The two tables of one twin run as Markdown, under its name."""
    from gradedge.experiments.tools.report import markdown_table

    log = twin_log(twin)
    return (f"## {name}: the twin of {log}\n\n" + markdown_table(GAP_HEADER, gap_rows(twin)) + "\n\n"
            + markdown_table(DETECTOR_HEADER, detector_rows(twin)))
