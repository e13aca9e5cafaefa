"""A sweep's results folder: its lock, what a resume finds there, ``--fresh``.

One sweep at a time writes into a folder: :func:`lock_folder` holds an exclusive
``flock`` on ``.sweep.lock`` for the whole run, and a second sweep into the folder
refuses with the holder's pid.  The kernel drops the lock when its process dies
however it dies, so the lock of a killed sweep is taken over by the next one
(the file stays: removing it would let two sweeps lock two different files).

``sweep.json`` records the objective and direction the trials in ``trials.csv`` were
scored with.  A rerun whose spec asks another objective recomputes the ``objective``
column of every stored trial from its full metrics (``metrics.jsonl``) before it
runs anything (:func:`reconcile`), or refuses when they are not stored.
"""

from __future__ import annotations

import json
import os
import socket
import time
from contextlib import contextmanager
from pathlib import Path

from gradedge.experiments.tools.sweep.spec import HEADLINE_METRICS, SweepError, SweepSpec
from gradedge.experiments.tools.sweep.summary import FRESH, format_cell, rewrite_trials, stored_values, writing

__all__ = ["LOCK_NAME", "RECORD_NAME", "lock_folder", "clear_folder", "reconcile", "write_record"]


LOCK_NAME = ".sweep.lock"


RECORD_NAME = "sweep.json"


#: The files a sweep writes into its folder (and ``--fresh`` removes), besides one
#: ``<metric>.png`` per headline metric.
_FILES = ("trials.csv", "metrics.jsonl", RECORD_NAME, "summary.csv", "best.toml", "spec.toml", "run.json",
          "workers.log")


@contextmanager
def lock_folder(out: Path):
    """Hold ``out/.sweep.lock`` exclusively while the block runs; :class:`SweepError`
    naming the holder when another process holds it."""
    import fcntl

    path = out / LOCK_NAME
    with writing(path):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 512, 0).decode("utf-8", "replace").strip() or "a process that has not said which"
            raise SweepError(f"another sweep is writing into this folder ({holder}): wait for it to finish or use "
                             f"another --out", file=str(out)) from None
        with writing(path):
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since "
                          f"{time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode(), 0)
        try:
            yield
        finally:
            try:
                os.ftruncate(fd, 0)
            except OSError:
                pass
    finally:
        os.close(fd)  # releases the lock


def clear_folder(out: Path) -> list:
    """``--fresh``: remove the files a sweep writes from ``out`` (nothing else); the
    removed paths."""
    removed = []
    for path in [*(out / n for n in _FILES), *(out / f"{m}.png" for m in HEADLINE_METRICS)]:
        if path.is_file():
            with writing(path):
                path.unlink()
            removed.append(path)
    return removed


def _read_record(out: Path) -> dict | None:
    path = out / RECORD_NAME
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise SweepError(f"unreadable ({exc}); {FRESH}", file=str(path)) from None
    if not isinstance(record, dict):
        raise SweepError(f"expected a JSON object; {FRESH}", file=str(path))
    return record


def write_record(out: Path, spec: SweepSpec) -> None:
    """``sweep.json``: the objective and direction the rows of trials.csv are scored with."""
    path = out / RECORD_NAME
    with writing(path):
        path.write_text(json.dumps({"objective": spec.objective, "direction": spec.direction}) + "\n",
                        encoding="utf-8")


def reconcile(spec: SweepSpec, out: Path, rows: dict, columns: list, objective_of, missing) -> list:
    """Make the stored rows of ``trials.csv`` (``rows``, trial_id -> row, updated in
    place) say what ``spec`` asks; the notes to tell the user, one line each.

    Another objective than the one recorded in ``sweep.json`` (or none recorded, unless
    the rows' objective column is the spec's headline metric column): each ok row's
    ``objective`` is recomputed with ``objective_of(metrics)`` from its full metrics in
    ``metrics.jsonl`` (``missing`` when the metrics lack it) and trials.csv rewritten;
    :class:`SweepError` when a row's metrics are not stored there or every row's lack
    the objective.  Another direction:
    nothing stored depends on it (the best point is picked again at the end).
    """
    if not rows:
        return []
    ok = {k: r for k, r in rows.items() if r["status"] == "ok"}
    record = _read_record(out) or {}
    notes = []
    before = record.get("objective")
    if before is None and spec.objective in HEADLINE_METRICS and all(
            r["objective"] == r[spec.objective] or r[spec.objective] == "" for r in ok.values()):
        before = spec.objective  # a folder of before sweep.json, scored with this objective
    if before != spec.objective and ok:
        values = stored_values(out / "metrics.jsonl", objective_of)
        lacking = [k for k in ok if k not in values]
        was = repr(before) if before is not None else "not recorded"
        if lacking:
            raise SweepError(f"the objective changed ({was} -> {spec.objective!r}) and {len(lacking)} of the "
                             f"{len(ok)} stored trials have no full metrics in metrics.jsonl to recompute it from; "
                             f"{FRESH}", file=str(out / "trials.csv"))
        lack = [k for k in ok if values[k] is missing]
        if len(lack) == len(ok):
            raise SweepError(f"objective {spec.objective!r} is not a metric of metrics.json", file=spec.source)
        if lack:  # as a trial that lacks it stops a fresh sweep
            raise SweepError(f"objective {spec.objective!r} is not a metric of {len(lack)} of the {len(ok)} stored "
                             f"trials' metrics (trial {lack[0]}, among others); choose one every trial has",
                             file=spec.source)
        for k, row in ok.items():
            v = values[k]
            row["objective"] = format_cell(v if isinstance(v, (int, float)) and not isinstance(v, bool) else None)
        rewrite_trials(out / "trials.csv", columns, rows.values())
        notes.append(f"{out}: the objective changed ({was} -> {spec.objective!r}): recomputed for the {len(ok)} "
                     f"stored trials from metrics.jsonl")
    if record.get("direction", spec.direction) != spec.direction:
        notes.append(f"{out}: the direction changed ({record['direction']} -> {spec.direction}): the best point is "
                     f"picked again from the stored trials")
    return notes
