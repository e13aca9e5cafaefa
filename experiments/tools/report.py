"""``gradedge report``: saved runs side by side, as text and as one self-contained HTML page.

Each run is a complete results folder (:func:`gradedge.experiments.tools.check.load_metrics`):
its ``metrics.json``, ``config.toml`` and ``run.json``.  The report is

* a table of the headline — κ with its 95 % interval, the rate and its chance, the own
  features per scan and their truth, the paper's count — one row per run;
* for every two runs of the same windows (the same experiment but for the detector and
  its placement: :func:`gradedge.experiments.tools.check.experiment_identity`), κ's
  paired difference over those windows with its interval and p-value
  (:func:`gradedge.experiments.scoring.protocol.paired_difference_windows`, from the
  ``repeatability.headline_windows`` each run saved) — *significant* when the interval
  excludes 0; runs of different windows are compared by their intervals only, and the
  report says so;
* a plot of κ with its interval per run, and every figure the runs wrote;
* each run's config and provenance;
* for a twin run (``gradedge twin``: a folder with ``twin.json``), the sim-to-real gap
  instead: the sensor's and the detectors' gaps beside their targets and real-vs-real
  floors (:mod:`gradedge.experiments.tools.twin_report`) and the twin's figure.

``report.html`` embeds everything (figures as data URIs, no scripts, no server) and
opens in any browser; ``report.md`` holds the tables.  Reading runs imports no
detector plugin: only the saved files are read.
"""

from __future__ import annotations

import base64
import html
import math
import zlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

from gradedge.experiments.scoring.metrics import format_p

__all__ = ["SavedRun", "load_run", "comparison", "report_text", "write_report", "markdown_table", "REPORT_STREAM"]

#: The paired bootstraps of a report draw from ``default_rng([REPORT_STREAM, crc32(a), crc32(b)])``
#: (the two runs' folder names: a pair's interval whatever other runs are shown).
REPORT_STREAM = 6000
#: Figure files of a run folder that the report shows.
FIGURE_SUFFIXES = (".png", ".svg")


@dataclass(eq=False)
class SavedRun:
    """One results folder, read."""

    path: Path
    metrics: dict
    tables: dict | None
    provenance: dict = field(default_factory=dict)
    twin: dict | None = None  # a twin run's twin.json (its metrics are then empty)

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def detector(self) -> str:
        return self.metrics.get("detector") or (self.metrics.get("config") or {}).get("detector", "?")

    @property
    def source(self) -> str:
        m = self.metrics
        if m.get("dimension") == 3:
            return f"{(m.get('config') or {}).get('scene', '?')} ({m['sensor']['name']})"
        return m.get("scene") or Path(str(m.get("source", "?"))).name


def load_run(path) -> SavedRun:
    """A complete results folder (errors name the path: see :func:`check.load_metrics`)."""
    from gradedge.experiments.tools.check import load_metrics, load_run_tables

    from gradedge.experiments.config import ConfigError
    from gradedge.experiments.results import require_complete

    p = Path(path)
    folder = (p if p.is_dir() else p.parent).resolve()  # results/latest: the folder it points at, by its name
    twin_path = folder / "twin.json"
    twin = None
    if (p.is_dir() or p.name == "twin.json") and twin_path.is_file() and not (folder / "metrics.json").is_file():
        require_complete(folder)  # a twin run is read only complete, as any other
        try:
            twin = json.loads(twin_path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"cannot read the twin's gaps: {exc.strerror or exc}", file=str(twin_path)) from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"not a twin.json (invalid JSON: {exc})", file=str(twin_path)) from None
        if not isinstance(twin, dict):
            raise ConfigError(f"not a twin.json (a JSON object of gaps expected, got {type(twin).__name__})",
                              file=str(twin_path))
        from gradedge.experiments.twin.targets import check_twin

        check_twin(twin, twin_path)  # numbers a run can give, or one line naming the key
        metrics, tables = {}, None
    else:
        metrics, tables = load_metrics(p), load_run_tables(folder)  # these check the run is complete
        check_metrics(metrics, str(p / "metrics.json" if p.is_dir() else p))
    run_json = folder / "run.json"
    prov = json.loads(run_json.read_text(encoding="utf-8")) if run_json.is_file() else {}
    return SavedRun(folder, metrics, tables, prov, twin)


_NUMBER = (int, float, type(None))
#: What the report reads of a metrics.json, by dotted path, and the types it may hold
#: (absent is fine: the report says so); a run's own writer gives these.
_READS = {"detector": (str,), "scene": (str,), "source": (str,), "dimension": (int,), "config": (dict,),
          "config.detector": (str,), "config.scene": (str,), "sensor": (dict,), "sensor.name": (str,),
          "repeatability": (dict,), "repeatability.headline": (dict, type(None)),  # None: the cell not in the table
          "repeatability.headline.kappa": _NUMBER,
          "repeatability.headline.kappa_ci95": (list, type(None)), "repeatability.headline.rate": _NUMBER,
          "repeatability.headline.chance": _NUMBER, "repeatability.headline_windows": (dict, type(None)),
          "repeatability.own_features_per_scan": _NUMBER, "repeatability.windows": (int,),
          "truth": (dict, type(None)), "truth.own": (dict, type(None)), "truth.own.precision": _NUMBER,
          "truth.own.recall": _NUMBER, "paper_count": (dict,), "paper_count.found_from_all_poses": (int,)}


#: The ranges a run's numbers lie in (a share in [0, 1], a count >= 0, κ at most 1), finite.
_RANGES = {"repeatability.headline.kappa": (-math.inf, 1.0), "repeatability.headline.rate": (0.0, 1.0),
           "repeatability.headline.chance": (0.0, 1.0), "repeatability.own_features_per_scan": (0.0, math.inf),
           "repeatability.windows": (0, math.inf), "truth.own.precision": (0.0, 1.0), "truth.own.recall": (0.0, 1.0),
           "paper_count.found_from_all_poses": (0, math.inf)}


def check_metrics(metrics: dict, file: str) -> None:
    """A :class:`~gradedge.experiments.config.ConfigError` naming ``file`` and the key when
    a value the report reads has a type a run never writes, or a number outside its
    range (:data:`_RANGES`; NaN or infinity too): a hand-edited or foreign file."""
    from gradedge.experiments.config import ConfigError

    for key, types in _READS.items():
        node, parts = metrics, key.split(".")
        for part in parts:
            node = node.get(part, _ABSENT) if isinstance(node, dict) else _ABSENT
        if node is _ABSENT:
            continue
        if isinstance(node, bool) or not isinstance(node, types):
            raise ConfigError(f"not a metrics.json of a run: {key} is {type(node).__name__} "
                              f"({', '.join(t.__name__ for t in types)} expected)", file=file)
        lo, hi = _RANGES.get(key, (None, None))
        if lo is not None and isinstance(node, (int, float)) and not (math.isfinite(node) and lo <= node <= hi):
            raise ConfigError(f"not a metrics.json of a run: {key} is {node!r} (a finite number from {lo:g} to "
                              f"{hi:g} expected)", file=file)
    ci = ((metrics.get("repeatability") or {}).get("headline") or {}).get("kappa_ci95")
    if ci is not None and not (len(ci) == 2 and all(isinstance(v, _NUMBER) and not isinstance(v, bool) for v in ci)):
        raise ConfigError("not a metrics.json of a run: repeatability.headline.kappa_ci95 is not two numbers",
                          file=file)


_ABSENT = object()


def _headline(run: SavedRun) -> dict:
    return ((run.metrics.get("repeatability") or {}).get("headline")) or {}


def _same_windows(a: SavedRun, b: SavedRun) -> bool:
    """Whether two runs scored the same windows: the same source, sensor, seed,
    realisations and (a multi-beam scene's) poses per window, by the same protocol version
    (whatever the detector, its placement and the scoring settings), with the per-window
    parts saved."""
    from gradedge.experiments.tools.check import experiment_identity

    if a.tables is None or b.tables is None:
        return False
    def windows_of(r):  # what the windows are made of: the source, its sensor, the seed, the realisations
        ident = experiment_identity(r.tables, r.metrics)
        e = ident.get("experiment") or {}
        return {k: ident.get(k) for k in ("scene", "scene_sha256", "log", "sensor", "ladar", "windows")} | {
            "seed": e.get("seed"), "truth_tolerance": e.get("truth_tolerance"),
            "repeats": (ident.get("protocol") or {}).get("repeats"),
            "poses_per_window": (ident.get("protocol") or {}).get("poses_per_window"),
            "protocol_version": (r.metrics.get("repeatability") or {}).get("protocol_version")}

    ia, ib = windows_of(a), windows_of(b)
    wa = (a.metrics.get("repeatability") or {}).get("headline_windows")
    wb = (b.metrics.get("repeatability") or {}).get("headline_windows")
    return ia == ib and wa is not None and wb is not None and len(wa["rate"]) == len(wb["rate"])


def comparison(runs: list[SavedRun], bootstrap: int = 1000) -> list[dict]:
    """Every two runs: ``{"a", "b", "same_windows", "kappa_diff", "ci95_low", "ci95_high",
    "p_value", "significant"}`` (module docstring), with shared windows also ``windows``
    and ``windows_paired`` (those where both runs have a rate); without them only
    ``kappa_diff`` (from the two headlines) and whether the intervals overlap.  Twin runs
    have no κ of their own to compare: they are left out."""
    import numpy as np

    from gradedge.experiments.scoring.protocol import paired_difference_windows

    runs = [r for r in runs if r.twin is None]

    def parts(r):
        w = r.metrics["repeatability"]["headline_windows"]
        return tuple(np.array([np.nan if v is None else v for v in w[k]], dtype=np.float64)
                     for k in ("rate", "chance_uniform", "chance_rotated"))

    out = []
    for i, a in enumerate(runs):
        for j in range(i + 1, len(runs)):
            b = runs[j]
            row = {"a": a.name, "b": b.name, "same_windows": _same_windows(a, b)}
            if row["same_windows"]:
                pa = parts(a)
                d = paired_difference_windows(pa, parts(b), seed=(REPORT_STREAM, zlib.crc32(a.name.encode()),
                                                                         zlib.crc32(b.name.encode())),
                                              bootstrap=bootstrap)
                lo, hi = d.get("ci95_low"), d.get("ci95_high")
                # a window where either found nothing has no rate: the pair is over the others
                row.update({k: d.get(k) for k in ("kappa_diff", "ci95_low", "ci95_high", "p_value")},
                           significant=None if lo is None else bool(lo > 0 or hi < 0),
                           windows=len(pa[0]), windows_paired=int(d.get("windows", 0)))
            else:
                ha, hb = _headline(a), _headline(b)
                ka, kb = ha.get("kappa"), hb.get("kappa")
                ca, cb = ha.get("kappa_ci95"), hb.get("kappa_ci95")
                row.update(kappa_diff=None if ka is None or kb is None else ka - kb, ci95_low=None, ci95_high=None,
                           p_value=None,
                           significant=None if not (ca and cb) else bool(ca[0] > cb[1] or cb[0] > ca[1]))
            out.append(row)
    return out


def _f(v, d=3) -> str:
    return "—" if v is None else f"{v:.{d}f}"


def _rows(runs: list[SavedRun]) -> list[list[str]]:
    rows = []
    for r in runs:
        h = _headline(r)
        rep = r.metrics.get("repeatability") or {}
        own = ((r.metrics.get("truth") or {}).get("own")) or {}
        pc = r.metrics.get("paper_count") or {}
        ci = h.get("kappa_ci95")
        if not h:
            kappa = "not scored"
        elif h.get("kappa") is None:
            kappa = "no features"
        else:
            kappa = f"{h['kappa']:.3f} [{_f(ci and ci[0])}, {_f(ci and ci[1])}]"
        rows.append([r.name, r.source, r.detector, kappa, f"{_f(h.get('rate'), 2)} ({_f(h.get('chance'), 2)})",
                     _f(rep.get("own_features_per_scan"), 1), f"{_f(own.get('precision'), 2)} / {_f(own.get('recall'), 2)}",
                     str(pc.get("found_from_all_poses", "—")), str(rep.get("windows", "—"))])
    return rows


HEADER = ["run", "source", "detector", "κ [95 %] (ε 0.2 m, 20 a scan)", "rate (chance)", "own/scan",
          "own truth P / R", "paper's count", "windows"]


def markdown_table(header, rows) -> str:
    """A Markdown table of ``rows`` (lists of cells) under ``header``."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _pair_rows(pairs) -> list[list[str]]:
    out = []
    for p in pairs:
        if p["same_windows"]:
            d = "—" if p["kappa_diff"] is None else \
                f"{p['kappa_diff']:+.3f} [{_f(p['ci95_low'])}, {_f(p['ci95_high'])}]"
            n, k = p.get("windows"), p.get("windows_paired")
            over = "the same windows" if k is None or k == n else f"the {k} of {n} windows both scored"
            how = f"paired over {over}, p {format_p(p['p_value'])}"
        else:
            d = "—" if p["kappa_diff"] is None else f"{p['kappa_diff']:+.3f}"
            how = "different windows: intervals only"
        sig = {True: "yes", False: "no", None: "—"}[p["significant"]]
        out.append([f"{p['a']} − {p['b']}", d, sig, how])
    return out


PAIR_HEADER = ["κ(a) − κ(b)", "difference [95 %]", "significant", "how"]


def report_text(runs: list[SavedRun], pairs: list[dict]) -> str:
    """The report's tables as Markdown (what the console prints)."""
    from gradedge.experiments.tools.twin_report import twin_text

    scored = [r for r in runs if r.twin is None]
    parts = [markdown_table(HEADER, _rows(scored))] if scored else []
    if pairs:
        parts.append(markdown_table(PAIR_HEADER, _pair_rows(pairs)))
    parts += [twin_text(r.name, r.twin) for r in runs if r.twin is not None]
    return "\n\n".join(parts)


def _kappa_plot(runs: list[SavedRun]) -> bytes:
    import numpy as np

    from gradedge.experiments.viz.plots import new_figure

    fig, ax = new_figure(figsize=(max(4.0, 1.2 * len(runs) + 2), 3.2))
    x = np.arange(len(runs))
    for i, r in enumerate(runs):
        h = _headline(r)
        if h.get("kappa") is None:
            ax.text(i, 0.02, "no features" if h else "not scored", ha="center", va="bottom", fontsize=7, rotation=90)
            continue
        ci = h.get("kappa_ci95") or [h["kappa"], h["kappa"]]
        ax.errorbar([i], [h["kappa"]], yerr=[[h["kappa"] - ci[0]], [ci[1] - h["kappa"]]], fmt="o", capsize=4, color="C0")
    ax.axhline(0.0, color="0.4", lw=0.6)
    ax.set_xticks(x, [f"{r.detector}\n{r.source}" for r in runs], fontsize=7)
    ax.set_xlim(-0.6, len(runs) - 0.4)
    ax.set_ylabel("κ (95 % interval)")
    ax.set_title("per-feature repeatability beyond chance, ε 0.2 m, 20 a scan", fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def _img(data: bytes, mime: str, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{base64.b64encode(data).decode("ascii")}">'


def _table_html(header, rows) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


STYLE = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;color:#222}"
         "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:.25em .6em;text-align:right}"
         "td:first-child,th:first-child{text-align:left}img{max-width:100%;border:1px solid #ddd;margin:.5em 0}"
         "pre{background:#f6f6f6;padding:.6em;overflow:auto;font-size:85%}details{margin:.4em 0}")


def write_report(runs: list[SavedRun], pairs: list[dict], out_dir) -> list[Path]:
    """``report.md`` and ``report.html`` (module docstring) into ``out_dir``."""
    out_dir = Path(out_dir)
    md = out_dir / "report.md"
    md.write_text("# gradedge report\n\n" + report_text(runs, pairs) + "\n", encoding="utf-8")
    from gradedge.experiments.tools import twin_report

    scored = [r for r in runs if r.twin is None]
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>gradedge report</title>",
             f"<style>{STYLE}</style></head><body><h1>gradedge report</h1>",
             f"<p>{len(runs)} saved run(s).  κ = (rate − chance) / (1 − chance): 0 is random placement, "
             "1 every visible feature found again.</p>"]
    if scored:
        parts.append(_table_html(HEADER, _rows(scored)))
    if pairs:
        parts += ["<h2>Differences</h2>", _table_html(PAIR_HEADER, _pair_rows(pairs)),
                  "<p>Paired over the same windows: a bootstrap of the windows both runs scored; significant "
                  "when its 95 % interval excludes 0.  Different windows: significant when the two intervals "
                  "do not overlap (a stricter test).</p>"]
    if scored:
        parts.append(_img(_kappa_plot(scored), "image/png", "kappa per run"))
    for r in runs:
        if r.twin is not None:
            from gradedge.experiments.tools.twin_report import twin_log

            log = twin_log(r.twin)
            parts += [f"<h2>{html.escape(r.name)}</h2><p>the twin of {html.escape(str(log))}: the gap on the held-out "
                      "scans, each beside its target and the real-vs-real floor it reads against</p>",
                      _table_html(twin_report.GAP_HEADER, twin_report.gap_rows(r.twin)),
                      _table_html(twin_report.DETECTOR_HEADER, twin_report.detector_rows(r.twin))]
        else:
            parts.append(f"<h2>{html.escape(r.name)}</h2><p>{html.escape(r.source)}, detector "
                         f"{html.escape(r.detector)}</p>")
        for fig in sorted(p for p in r.path.iterdir() if p.suffix in FIGURE_SUFFIXES):
            mime = "image/svg+xml" if fig.suffix == ".svg" else "image/png"
            parts.append(f"<figure>{_img(fig.read_bytes(), mime, fig.name)}<figcaption>{html.escape(fig.name)}"
                         "</figcaption></figure>")
        cfg = r.path / "config.toml"
        if cfg.is_file():
            parts.append(f"<details><summary>config.toml</summary><pre>{html.escape(cfg.read_text('utf-8'))}</pre>"
                         "</details>")
        if r.provenance:
            parts.append("<details><summary>run.json (provenance)</summary><pre>"
                         f"{html.escape(json.dumps(r.provenance, indent=2))}</pre></details>")
    parts.append("</body></html>")
    page = out_dir / "report.html"
    page.write_text("\n".join(parts), encoding="utf-8")
    return [md, page]
