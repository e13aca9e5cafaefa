"""A sweep's files: ``trials.csv`` (appended as trials finish), ``summary.csv``, the best point and the plots."""

from __future__ import annotations

import csv
import json
import math
import os
from contextlib import contextmanager
from pathlib import Path

from gradedge.experiments.tools.sweep.points import Trial
from gradedge.experiments.tools.sweep.spec import HEADLINE_METRICS, SweepError, SweepSpec

__all__ = ["summary_figure", "TrialsFile", "trial_columns", "format_cell", "parse_number", "read_trials", "rewrite_trials",
           "stored_values", "writing", "summarise", "write_summary", "best_point", "plot_summary", "FRESH"]


#: What to say when a results folder cannot be resumed.
FRESH = "rerun with --fresh to start over, or use another --out"


@contextmanager
def writing(path):
    """An OSError while writing ``path`` (a full disk, ``ulimit -f``, a folder made
    read-only) as one :class:`SweepError` line naming the file."""
    try:
        yield
    except OSError as exc:
        raise SweepError(f"cannot write: {exc.strerror or exc}" + (f" [Errno {exc.errno}]" if exc.errno else ""),
                         file=str(path)) from None


def _undecodable(path, exc: UnicodeDecodeError) -> SweepError:
    return SweepError(f"not a UTF-8 text file (undecodable byte at offset {exc.start}), not one this sweep wrote; "
                      f"{FRESH}", file=str(path))


# --------------------------------------------------------------------------- results files
def trial_columns(spec: SweepSpec) -> list:
    return ["trial_id", *spec.keys, "seed", *HEADLINE_METRICS, "objective", "status", "error", "seconds"]


def format_cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def parse_number(text):
    if text in (None, ""):
        return None
    try:
        v = float(text)
    except ValueError:
        return None
    return int(v) if v.is_integer() and "." not in text and "e" not in text.lower() else v


def read_trials(path: Path, columns: list) -> dict:
    """trial_id -> row (last row of an id wins); :class:`SweepError` naming the file for
    another sweep's file or one that is not a CSV of text."""
    if not path.exists() or path.stat().st_size == 0:
        return {}
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames != columns:
                raise SweepError(f"holds the trials of another sweep (columns {', '.join(reader.fieldnames or [])}; "
                                 f"this spec writes {', '.join(columns)}): the swept keys changed; {FRESH}",
                                 file=str(path))
            rows = {}
            for row in reader:
                if row.get("status") in ("ok", "error") and row.get("trial_id"):
                    rows[row["trial_id"]] = row
    except UnicodeDecodeError as exc:
        raise _undecodable(path, exc) from None
    except csv.Error as exc:
        raise SweepError(f"not a CSV file this sweep wrote ({exc}); {FRESH}", file=str(path)) from None
    except OSError as exc:
        raise SweepError(f"cannot read: {exc.strerror or exc}", file=str(path)) from None
    return rows


def rewrite_trials(path: Path, columns: list, rows) -> None:
    """Replace ``path`` by ``rows`` (dicts of ``columns``), atomically."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with writing(path):
        try:
            with tmp.open("w", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=columns)
                w.writeheader()
                w.writerows(rows)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)


def stored_values(path: Path, lookup) -> dict:
    """trial_id -> ``lookup(metrics)`` of each trial in ``metrics.jsonl`` (one JSON
    object ``{"trial_id", "metrics"}`` a line), read line by line so that only the
    looked-up values are held; a line cut by a crash is skipped."""
    out = {}
    if not path.exists():
        return out
    try:
        with path.open(encoding="utf-8") as f:
            for line in f:
                try:
                    record = json.loads(line)
                    out[record["trial_id"]] = lookup(record["metrics"])
                except (ValueError, KeyError, TypeError):
                    continue
    except UnicodeDecodeError as exc:
        raise _undecodable(path, exc) from None
    except OSError as exc:
        raise SweepError(f"cannot read: {exc.strerror or exc}", file=str(path)) from None
    return out


class TrialsFile:
    """trials.csv, one row appended and flushed per finished trial; and each ok trial's
    full metrics as one line of ``metrics.jsonl`` beside it (what a resume with
    another objective recomputes it from)."""

    def __init__(self, path: Path, columns: list):
        self.path, self.columns = path, columns
        self.metrics_path = path.with_name("metrics.jsonl")
        with writing(path):
            new = not path.exists() or path.stat().st_size == 0
            if not new:
                with path.open("rb") as f:  # a row cut by a crash: start the next one on a new line
                    f.seek(-1, 2)
                    partial = f.read(1) not in (b"\n", b"\r")
            self._f = path.open("a", newline="", encoding="utf-8")
            if not new and partial:
                self._f.write("\n")
            self._w = csv.DictWriter(self._f, fieldnames=columns)
            if new:
                self._w.writeheader()
                self._f.flush()
        with writing(self.metrics_path):
            self._m = self.metrics_path.open("a", encoding="utf-8")
            if self._m.tell() > 0:
                with self.metrics_path.open("rb") as f:
                    f.seek(-1, 2)
                    if f.read(1) != b"\n":
                        self._m.write("\n")

    def append(self, trial: Trial, outcome: dict) -> dict:
        ok = "error" not in outcome
        row = {"trial_id": trial.trial_id, **{k: format_cell(v) for k, v in trial.point}, "seed": str(trial.seed)}
        values = outcome.get("values", {})
        row.update({k: format_cell(values.get(k)) for k in HEADLINE_METRICS})
        obj = outcome.get("objective")
        row["objective"] = format_cell(obj if isinstance(obj, (int, float)) and not isinstance(obj, bool) else None)
        row.update(status="ok" if ok else "error", error=outcome.get("error", ""),
                   seconds=f"{outcome.get('seconds', 0.0):.3f}")
        if ok and outcome.get("metrics") is not None:  # first: a row is never without its metrics
            with writing(self.metrics_path):
                self._m.write(json.dumps({"trial_id": trial.trial_id, "metrics": outcome["metrics"]}) + "\n")
                self._m.flush()
        with writing(self.path):
            self._w.writerow(row)
            self._f.flush()
        return row

    def close(self):
        for f, path in ((self._f, self.path), (self._m, self.metrics_path)):
            with writing(path):
                f.close()


def summarise(spec: SweepSpec, trials: list, rows: dict) -> list:
    """Per point (in spec order): mean, std (ddof 1) and count over the seeds' ok trials."""
    import numpy as np

    from gradedge.experiments.config import toml_value

    points: dict = {}
    for t in trials:  # keyed by the values' TOML text: a swept value may be a list (protocol.eps_m)
        points.setdefault(tuple((k, toml_value(v)) for k, v in t.point), (t.point, []))[1].append(t)
    out = []
    for point, ts in points.values():
        rs = [rows[t.trial_id] for t in ts if t.trial_id in rows]
        ok = [r for r in rs if r["status"] == "ok"]
        entry = {"point": point, "trials": [t.trial_id for t in ts], "n_seeds": len(ts), "n_ok": len(ok),
                 "n_error": len(rs) - len(ok), "metrics": {}}
        for key in (*HEADLINE_METRICS, "objective"):
            vals = np.array([v for v in (parse_number(r[key]) for r in ok) if v is not None], dtype=float)
            entry["metrics"][key] = {"mean": float(vals.mean()) if vals.size else None,
                                     "std": float(vals.std(ddof=1)) if vals.size > 1 else None,
                                     "count": int(vals.size)}
        out.append(entry)
    return out


def write_summary(path: Path, spec: SweepSpec, summary: list) -> None:
    stats = ("mean", "std", "count")
    cols = [*spec.keys, "n_seeds", "n_ok", "n_error",
            *(f"{k}_{s}" for k in (*HEADLINE_METRICS, "objective") for s in stats)]
    with writing(path), path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for e in summary:
            w.writerow([*(format_cell(v) for _, v in e["point"]), e["n_seeds"], e["n_ok"], e["n_error"],
                        *(format_cell(e["metrics"][k][s]) for k in (*HEADLINE_METRICS, "objective") for s in stats)])


def best_point(spec: SweepSpec, summary: list):
    """The point whose objective's mean over its seeds is best; only a point with the
    objective at every seed is scored (as Optuna fails a point that lacks one): a mean over
    the one seed that found something would beat points measured at all of them."""
    scored = [e for e in summary if e["metrics"]["objective"]["mean"] is not None
              and e["metrics"]["objective"]["count"] == e["n_seeds"]]
    if not scored:
        return None
    sign = 1.0 if spec.direction == "maximize" else -1.0
    # the first point of the spec wins a tie
    return max(scored, key=lambda e: (sign * e["metrics"]["objective"]["mean"], -summary.index(e)))


def ties(summary: list, best: dict | None) -> list:
    """The other points whose objective equals the best one's (the first of them in the
    spec's order is the best: a tie is said, not picked silently)."""
    if best is None:
        return []
    v = best["metrics"]["objective"]["mean"]
    return [e for e in summary if e is not best and e["metrics"]["objective"]["mean"] == v]


def plot_summary(out_dir: Path, spec: SweepSpec, summary: list) -> list:
    """``<metric>.png``: each headline metric against each swept key, mean ± std over
    seeds (:func:`summary_figure`)."""
    paths = []
    for metric in HEADLINE_METRICS:
        fig = summary_figure(spec, summary, metric)
        path = out_dir / f"{metric}.png"
        with writing(path):
            fig.savefig(path, dpi=90, bbox_inches="tight")
        paths.append(path)
    return paths


def summary_figure(spec: SweepSpec, summary: list, metric: str):
    """One panel per swept key: ``metric``'s mean ± std over seeds at each point.  With
    more than one swept key, the points of a panel are coloured by the next key's value
    (a legend outside the axes says which), each colour joined along x: the points of
    the other keys are told apart rather than stacked in one column."""
    import matplotlib
    import numpy as np

    from gradedge.experiments.viz.plots import new_figure, outside_legend

    n = len(spec.params)
    fig, axes = new_figure(1, n, figsize=(4.0 * n + (1.6 if n > 1 else 0.0), 3.2), squeeze=False)
    for i, (ax, param) in enumerate(zip(axes[0], spec.params)):
        xs = [dict(e["point"])[param.key] for e in summary]
        ys = [e["metrics"][metric]["mean"] for e in summary]
        es = [e["metrics"][metric]["std"] or 0.0 for e in summary]
        numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
        if numeric:
            xv = np.array(xs, dtype=float)
        else:
            labels = list(dict.fromkeys(format_cell(x) for x in xs))
            xv = np.array([labels.index(format_cell(x)) for x in xs], dtype=float)
            ax.set_xticks(range(len(labels)), labels)
            ax.set_xlim(-0.5, len(labels) - 0.5)
        by = spec.params[(i + 1) % n].key if n > 1 else None
        groups: dict = {}
        for j, e in enumerate(summary):
            groups.setdefault(format_cell(dict(e["point"])[by]) if by else "", []).append(j)
        colours = [f"C{g}" for g in range(len(groups))] if len(groups) <= 10 else \
            [tuple(c) for c in matplotlib.colormaps["viridis"](np.linspace(0, 1, len(groups)))]
        plotted = False
        for colour, (label, idx) in zip(colours, groups.items()):
            idx = [j for j in idx if ys[j] is not None]
            if not idx:
                continue
            plotted = True
            idx.sort(key=lambda j: xv[j])
            ax.errorbar(xv[idx], np.array([ys[j] for j in idx], dtype=float), yerr=np.array([es[j] for j in idx]),
                        fmt="o-" if by and numeric else "o", capsize=3, ms=4, lw=0.8, color=colour,
                        label=f"{by} = {label}" if by else None)
        if by and plotted:
            outside_legend(ax)
        if numeric and param.log:
            ax.set_xscale("log")
        ax.set_xlabel(param.key)
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{metric}: mean ± std over {len(spec.seeds)} seed(s)", fontsize=10)
    fig.tight_layout()
    return fig
