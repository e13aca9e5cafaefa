"""``gradedge check``: a run's metrics against a golden file, for regression tests.

A golden file is TOML, one table per metric, keyed by its dotted path in
``metrics.json`` (list items by index: ``by_radius.3.gain_all``)::

    [golden]
    about = "paper_outdoor, default config, seed 0"

    [metrics."repeatability.headline.kappa"]
    value = 0.42         # the blessed value
    better = "higher"    # higher | lower | equal
    tolerance = 0.08     # absolute; or rel_tolerance = 0.1 (a fraction of value)

A new golden file's κ gets its run's own interval as tolerance (κ minus the interval's
low end): a regression is a κ drop beyond its 95 % interval.

A metric *holds* when it is within the tolerance of the golden value, or beyond it
on the better side (reported as ``improved``, with a hint to bless it); it is a
*regression* beyond it on the worse side (for ``equal``, on either side), or when
it is missing or not a number (``null``).  :func:`check` returns the rows;
:func:`update_golden` writes or refreshes a golden file from a run, keeping each
metric's tolerance and direction (new files get :data:`DEFAULT_METRICS`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from gradedge.experiments.config import ConfigError, dump_toml, read_toml

__all__ = ["DEFAULT_METRICS", "FROM_INTERVAL", "CheckRow", "check", "load_metrics", "update_golden", "format_table",
           "experiment_identity", "same_experiment", "golden_run_config", "load_run_tables"]

#: Metrics a new golden file holds: (path, better, tolerance, rel_tolerance).  A
#: tolerance :data:`FROM_INTERVAL` is the blessed run's own: κ minus the low end of its 95 %
#: interval, so that a regression is a κ drop beyond its interval.
FROM_INTERVAL = "interval"
DEFAULT_METRICS = (
    ("repeatability.headline.kappa", "higher", FROM_INTERVAL, None),
    ("repeatability.headline.rate", "higher", None, 0.25),
    ("truth.own.precision", "higher", 0.05, None),
    ("truth.own.recall", "higher", 0.05, None),
    ("paper_count.found_from_all_poses", "higher", 2.0, None),
    ("gain_all", "higher", 1.0, None),
    ("null_repeated_all", "equal", 0.0, None),
    ("truth.precision", "higher", 0.03, None),
    ("truth.recall", "higher", 0.03, None),
)
#: The tolerance of a κ blessed without an interval (a single window's pairs gave none).
KAPPA_TOLERANCE = 0.1
BETTER = ("higher", "lower", "equal")


@dataclass(frozen=True)
class CheckRow:
    """One metric's verdict: ``ok``, ``improved`` or ``REGRESSION``."""

    metric: str
    golden: float
    now: float | None
    change: float | None
    tolerance: float
    better: str
    verdict: str

    @property
    def holds(self) -> bool:
        return self.verdict != "REGRESSION"


def load_metrics(run_dir) -> dict:
    """``metrics.json`` of a complete results folder (or the file itself, in one); errors name the path.

    Only a complete result is read: a folder a killed run left (``.tmp-…``, its
    ``run.json`` without the completion mark) or one holding only ``metrics.json``
    is a :class:`~gradedge.experiments.results.ResultsError`
    (:func:`gradedge.experiments.results.incomplete`).
    """
    from gradedge.experiments.results import ResultsError, incomplete

    path = Path(run_dir)
    if not path.exists():
        raise ConfigError("no such results folder or metrics.json", file=str(path))
    if path.is_dir() and (path / "sweep.json").is_file():
        raise ResultsError(f"{path}: a sweep's folder, not one run's: its trials' metrics are in metrics.jsonl "
                           f"and trials.csv (docs/sweep.md); best.toml runs the best one again")
    why = incomplete(path if path.is_dir() else path.parent)
    if why is not None:
        raise ResultsError(why if path.is_dir() else f"{path}: not in a complete results folder: {why}")
    if path.is_dir():
        if not (path / "metrics.json").is_file():
            raise ResultsError(f"{path}: a complete run that wrote no metrics.json (compare, figures "
                               f"and detect of a scan file write none): check and report read the results "
                               f"of repeatability (report, of twin too)")
        path = path / "metrics.json"
    try:
        metrics = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read metrics: {exc.strerror or exc}", file=str(path)) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"not a metrics.json (invalid JSON: {exc})", file=str(path)) from None
    if not isinstance(metrics, dict):
        raise ConfigError(f"not a metrics.json (a JSON object of metrics expected, got {type(metrics).__name__})",
                          file=str(path))
    return metrics


def load_run_tables(run_dir) -> dict | None:
    """The config tables of a saved run (its ``config.toml``), or None when ``run_dir`` is a
    bare ``metrics.json`` without one beside it."""
    path = Path(run_dir)
    path = (path if path.is_dir() else path.parent) / "config.toml"
    return read_toml(path) if path.is_file() else None


def _lookup(metrics: dict, path: str):
    node = metrics
    for part in path.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return None
    return node


def _number(value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def _spec(path: str, body, source: str) -> tuple[float, str, float]:
    if not isinstance(body, dict):
        raise ConfigError("expected a table with value, better and tolerance", file=source, table=f"metrics.{path}")
    unknown = set(body) - {"value", "better", "tolerance", "rel_tolerance"}
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(sorted(unknown))}; expected value, better, tolerance or "
                          f"rel_tolerance", file=source, table=f"metrics.{path}")
    value = _number(body.get("value"))
    if value is None:
        raise ConfigError(f"value must be a finite number, got {body.get('value')!r}", file=source,
                          table=f"metrics.{path}")
    better = body.get("better", "higher")
    if better not in BETTER:
        raise ConfigError(f"better must be one of {', '.join(BETTER)}, got {better!r}", file=source,
                          table=f"metrics.{path}")
    tol, rel = body.get("tolerance"), body.get("rel_tolerance")
    if tol is not None and rel is not None:
        raise ConfigError("give tolerance or rel_tolerance, not both", file=source, table=f"metrics.{path}")
    t = _number(tol if tol is not None else (rel if rel is not None else 0.0))
    if t is None or t < 0:
        raise ConfigError(f"tolerances must be numbers >= 0, got {tol if tol is not None else rel!r}", file=source,
                          table=f"metrics.{path}")
    return value, better, (t * abs(value) if rel is not None else t)


def _golden(path) -> dict:
    data = read_toml(path)
    metrics = data.get("metrics")
    if not isinstance(metrics, dict) or not metrics:
        raise ConfigError("a golden file needs a [metrics.<name>] table per metric", file=str(path))
    unknown = set(data) - {"golden", "metrics", "run"}
    if unknown:
        raise ConfigError(f"unknown table(s) {', '.join(sorted(unknown))}; expected golden, metrics and run",
                          file=str(path))
    return data


# --------------------------------------------------------------------------- the golden's experiment
def _sha256(path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def experiment_identity(tables: dict, metrics: dict | None = None, log_sha256: str | None = None) -> dict:
    """What makes two runs the same experiment, from a run's config tables (a
    :class:`~gradedge.experiments.run_config.RunConfig`'s ``to_dict()``): the source (a
    scene's name and content hash, or a log's content hash — not its path), the 2-D
    ladar or multi-beam sensor, the detector, the feature placement, the seeds and
    scoring settings, the protocol table, and (from ``metrics``) the protocol's version."""
    ident = {k: tables.get(k) for k in ("experiment", "detector", "features", "ladar", "sensor", "protocol",
                                        "windows")}
    e = dict(ident.get("experiment") or {})
    for key in ("scene", "scene_sha256"):  # the source, named first
        if key in e:
            ident[key] = e.pop(key)
    ident["experiment"] = e
    log = dict(tables.get("log") or {})
    if log:
        path = log.pop("path", None)
        digest = log_sha256 or (_sha256(path) if path and Path(path).is_file() else None)
        # a log not found is no log: never the same experiment as another unreadable one
        ident["log"] = {**log, "sha256": digest or f"unreadable: {path}"}
    if metrics is not None:
        ident["protocol_version"] = (metrics.get("repeatability") or {}).get("protocol_version")
    return {k: v for k, v in ident.items() if v is not None}


#: The order differences are named in: the source first, the scoring last.
_IDENTITY_ORDER = ("scene", "scene_sha256", "log", "sensor", "ladar", "detector", "features", "experiment", "windows",
                   "protocol", "protocol_version")


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    keys = set(a) | set(b)
    rank = {k: i for i, k in enumerate(_IDENTITY_ORDER)}
    for k in sorted(keys, key=lambda k: (rank.get(k, len(rank)), k)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k} {_short(va)} (golden {_short(vb)})")
    return out


def _short(v) -> str:
    text = "none" if v is None else json.dumps(v) if not isinstance(v, str) else v
    return text if len(text) <= 40 else text[:37] + "..."


def same_experiment(run_tables: dict, metrics: dict, golden_path, blessing: bool = False) -> None:
    """Refuse, in one line (a :class:`ConfigError`), a run that is not the experiment the
    golden file records (:func:`experiment_identity`).  A golden that records none (no
    ``[run]`` tables: blessed before goldens recorded their experiment) is refused for a
    check, which could not tell another experiment from its own, and blessed again
    (``--update``) takes the run's.  ``blessing``: a new protocol version is what a blessing
    is for, and is not refused; another experiment is (its tolerances are the golden's,
    made for that one)."""
    data = _golden(golden_path)
    if "run" not in data:
        if blessing:
            return
        raise ConfigError(f"{golden_path}: this golden records no experiment ([run] tables), so a run of another "
                          f"would pass it; bless it again from a run of its experiment: gradedge check RUN_DIR "
                          f"--golden {golden_path} --update")
    g = data["golden"]
    want = experiment_identity(_resolve_paths(data["run"], golden_path), {"repeatability": {
        "protocol_version": g.get("protocol_version")}}, g.get("log_sha256"))
    have = experiment_identity(run_tables, metrics)
    diff = [d for d in _differences(have, want) if not (blessing and "protocol_version" in d)]
    if diff:
        fix = ("bless it into a new golden file: --golden NEW.toml --update" if blessing
               else "check a run of that experiment, or run it: gradedge check --golden FILE")
        raise ConfigError(f"the run is not the experiment this golden records: {'; '.join(diff[:4])}"
                          + (f"; and {len(diff) - 4} more" if len(diff) > 4 else "") + f" ({fix})",
                          file=str(golden_path))


def _resolve_paths(tables: dict, golden_path) -> dict:
    """A golden's run tables with a relative log path resolved against the golden's folder."""
    log = tables.get("log") or {}
    path = log.get("path")
    if path and not Path(path).is_absolute():
        tables = {**tables, "log": {**log, "path": str((Path(golden_path).resolve().parent / path).resolve())}}
    return tables


def golden_run_config(golden_path, log: str | None = None):
    """The :class:`~gradedge.experiments.run_config.RunConfig` of the experiment a golden
    records (its ``[run]`` tables; a log's path resolved against the golden's folder, or
    ``log`` instead); a log whose content is not the golden's is refused."""
    from gradedge.experiments.run_config import RunConfig

    data = _golden(golden_path)
    if "run" not in data:
        raise ConfigError("this golden records no experiment ([run] tables): bless it again from a run "
                          "(gradedge check RUN --golden FILE --update)", file=str(golden_path))
    tables = _resolve_paths(data["run"], golden_path)
    if log is not None:
        if "log" not in tables:
            raise ConfigError("--log: this golden's experiment is a scene, not a log", file=str(golden_path))
        tables = {**tables, "log": {**tables["log"], "path": str(log)}}
    config = RunConfig.from_dict(tables, source=str(golden_path))
    want = data["golden"].get("log_sha256")
    if config.kind == "log":
        if not Path(config.log).is_file():
            raise ConfigError(f"the golden's log {config.log} is not there; give it with --log PATH",
                              file=str(golden_path))
        if want and _sha256(config.log) != want:
            raise ConfigError(f"{config.log} is not the log this golden was blessed on (its SHA-256 differs)",
                              file=str(golden_path))
    return config


def check(metrics: dict, golden_path) -> list[CheckRow]:
    """Each metric of the golden file against ``metrics`` (module docstring)."""
    rows = []
    for name, body in _golden(golden_path)["metrics"].items():
        value, better, tol = _spec(name, body, str(golden_path))
        now = _number(_lookup(metrics, name))
        if now is None:
            rows.append(CheckRow(name, value, None, None, tol, better, "REGRESSION"))
            continue
        change = now - value
        worse = {"higher": -change, "lower": change, "equal": abs(change)}[better]
        if worse > tol * (1 + 1e-12):
            verdict = "REGRESSION"
        elif better != "equal" and -worse > tol * (1 + 1e-12):
            verdict = "improved"
        else:
            verdict = "ok"
        rows.append(CheckRow(name, value, now, change, tol, better, verdict))
    return rows


def update_golden(metrics: dict, golden_path, about: str | None = None,
                  run_tables: dict | None = None) -> tuple[Path, list[str]]:
    """Write ``golden_path`` with the values of ``metrics``: the metrics, tolerances and
    directions of the existing file, or :data:`DEFAULT_METRICS` for a new one; with the
    run's config tables (``run_tables``), the experiment it records (``[run]``, a log's
    path relative to the golden's folder, with the log's SHA-256 and the protocol's
    version in ``[golden]``), which ``check`` holds a run to and ``check --golden``
    runs.

    Returns the path and the metrics left out because this run has no number for
    them (a ratio whose chance level no draw reached is ``null``); none may be left
    out of an existing golden file, whose metrics are a promise."""
    path = Path(golden_path)
    specs = {}
    if path.exists():
        data = _golden(path)
        about = about or data.get("golden", {}).get("about")
        for name, body in data["metrics"].items():
            _spec(name, body, str(path))
            specs[name] = {k: v for k, v in body.items() if k != "value"}
    else:
        for name, better, tol, rel in DEFAULT_METRICS:
            if tol == FROM_INTERVAL:
                tol = _interval_tolerance(metrics, name)
            specs[name] = {"better": better, **({"tolerance": tol} if tol is not None else {"rel_tolerance": rel})}
    out = {"golden": {"about": about or "blessed with gradedge check --update"}, "metrics": {}}
    if run_tables is None and path.exists():
        run_tables = _golden(path).get("run")
    if run_tables is not None:
        run_tables = dict(run_tables)
        version = (metrics.get("repeatability") or {}).get("protocol_version")
        if version is not None:
            out["golden"]["protocol_version"] = version
        log = dict(run_tables.get("log") or {})
        if log.get("path") and Path(log["path"]).is_absolute():
            import os

            out["golden"]["log_sha256"] = _sha256(log["path"])
            log["path"] = os.path.relpath(log["path"], path.resolve().parent)
            run_tables["log"] = log
        out["run"] = run_tables
    missing = []
    for name, spec in specs.items():
        now = _number(_lookup(metrics, name))
        if now is None:
            missing.append(name)
            continue
        out["metrics"][name] = {"value": now, **spec}
    if missing and path.exists():
        raise ConfigError(f"cannot bless: metric(s) {', '.join(missing)} missing or not a number in this run "
                          f"(remove them from the golden file to drop them)", file=str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_dump_golden(out), encoding="utf-8")
    return path, missing


def _interval_tolerance(metrics: dict, path: str) -> float:
    """κ − the low end of its 95 % interval in ``metrics`` (``<path>_ci95`` beside
    ``path``), or :data:`KAPPA_TOLERANCE` when the run has none."""
    value = _number(_lookup(metrics, path))
    ci = _lookup(metrics, path + "_ci95")
    low = _number(ci[0]) if isinstance(ci, list) and ci else None
    return KAPPA_TOLERANCE if value is None or low is None else max(value - low, 0.0)


def _dump_golden(data: dict) -> str:
    # Metric names hold dots, so each is a quoted key of [metrics."<name>"].
    lines = dump_toml({"golden": data["golden"]}).splitlines() + [""]
    for name, body in data["metrics"].items():
        lines.append(f"[metrics.{json.dumps(name)}]")
        lines.extend(dump_toml({"x": body}).splitlines()[1:])
        lines.append("")
    if "run" in data:
        lines.append("# the experiment this golden records: what check holds a run to, and check --golden runs")
        lines.extend(dump_toml({"run": data["run"]}).splitlines()[2:])
    return "\n".join(lines)


def format_table(rows: list[CheckRow]) -> str:
    """metric, golden, now, change, verdict — one line each."""
    def f(v):
        return "missing" if v is None else f"{v:.4g}"

    width = max([len(r.metric) for r in rows] + [6])
    lines = [f"{'metric':<{width}}  {'golden':>9}  {'now':>9}  {'change':>9}  {'tol':>7}  verdict"]
    for r in rows:
        change = "" if r.change is None else f"{r.change:+.4g}"
        lines.append(f"{r.metric:<{width}}  {f(r.golden):>9}  {f(r.now):>9}  {change:>9}  "
                     f"{('±' if r.better == 'equal' else '') + f'{r.tolerance:.3g}':>7}  {r.verdict}"
                     + (f" ({r.better} is better)" if r.verdict != "ok" else ""))
    return "\n".join(lines)
