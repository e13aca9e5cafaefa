"""Running a sweep: the tasks run on the workers, the local and Dask runners, :func:`run_sweep`.

Execution is described in :mod:`gradedge.experiments.tools.sweep` ("Execution").
"""

from __future__ import annotations

import os
import shutil
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from gradedge.experiments.config import dump_toml
from gradedge.experiments.run_config import RunConfig
from gradedge.experiments.tools.sweep.folder import clear_folder, lock_folder, reconcile, write_record
from gradedge.experiments.tools.sweep.points import check_sources, expand_trials, resolve_trial
from gradedge.experiments.tools.sweep.spec import EXTRA, HEADLINE_METRICS, SweepError, SweepSpec
from gradedge.experiments.tools.sweep.summary import TrialsFile, best_point, parse_number, plot_summary, read_trials, \
    summarise, trial_columns, write_summary, writing

__all__ = ["SweepResult", "ObjectiveMissing", "run_sweep", "open_client", "simulate_group", "simulate_task", "evaluate_trial", "trial_task"]


# --------------------------------------------------------------------------- tasks (run on the workers)
_MISSING = object()


def _lookup(metrics: dict, key: str):
    node = metrics
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _objective_value(metrics: dict, key: str):
    """The objective of a trial: the metric, or its lower bound ``<key>_gt`` when the
    metric is undefined (a ratio to a chance level no draw reached)."""
    value = _lookup(metrics, key)
    if value is None:
        bound = _lookup(metrics, key + "_gt")
        value = None if bound is _MISSING else bound
    return value


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    line = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return line if len(line) <= 300 else line[:297] + "..."


@lru_cache(maxsize=8)
def _scene(name: str):
    """A worker loads each scene once."""
    import gradedge.scenes as scenes

    return scenes.load(name)


def simulate_group(config: dict):
    """The windows (and truth visibility) of a trial's group, ``(windows, visible, seconds)``
    (:func:`gradedge.experiments.pipeline.experiment.shared_windows`)."""
    from gradedge.experiments.pipeline.experiment import shared_windows

    t0 = time.perf_counter()
    cfg = RunConfig.from_dict(config)
    windows, visible = shared_windows(cfg, scene=_scene(cfg.experiment.scene))
    return windows, visible, time.perf_counter() - t0


def simulate_task(config: dict):
    """Task: :func:`simulate_group`, or ``{"error": line}``: never raises, so that the
    trials of a group that cannot be simulated become error rows (and a worker logs
    no traceback)."""
    try:
        return simulate_group(config)
    except Exception as exc:  # noqa: BLE001 - recorded by each trial of the group
        return {"error": _one_line(exc)}


def evaluate_trial(config: dict, log: bool = False, shared=None) -> dict:
    """A trial's ``metrics.json`` dict: the run of its config
    (:func:`gradedge.experiments.pipeline.experiment.run_experiment`), on the group's
    windows (``shared`` from :func:`simulate_group`, simulated here if None) for a scene."""
    from gradedge.experiments.pipeline.experiment import run_experiment

    cfg = RunConfig.from_dict(config)
    if log or cfg.kind == "log":
        return run_experiment(cfg).metrics()
    return run_experiment(cfg, shared=None if shared is None else shared[:2],
                          scene=_scene(cfg.experiment.scene)).metrics()


def trial_task(config: dict, log: bool, objective: str, shared=None) -> dict:
    """Task: a trial's outcome, ``{"values", "objective", "metrics", "seconds"}`` or ``{"error", "seconds"}``;
    never raises (a trial's error is a row of the results, not the end of the sweep)."""
    t0 = time.perf_counter()
    if isinstance(shared, dict):  # the group's simulation failed
        return {"error": shared["error"], "seconds": 0.0}
    try:
        metrics = evaluate_trial(config, log, shared)
    except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
        return {"error": _one_line(exc), "seconds": time.perf_counter() - t0}
    values = {}
    for key in HEADLINE_METRICS:
        v = _lookup(metrics, key)
        values[key] = None if v is _MISSING else v
    obj = _objective_value(metrics, objective)
    missing = obj is _MISSING
    return {"values": values, "objective": None if missing else obj, "objective_missing": missing,
            "metrics": metrics, "seconds": time.perf_counter() - t0,
            "simulate_seconds": shared[2] if shared is not None else None}


# --------------------------------------------------------------------------- runners
class _LocalRunner:
    """The tasks in this process, one after the other; each group simulated once."""

    def __init__(self, objective):
        self.objective = objective
        self._shared: dict = {}
        self.simulate_s = 0.0

    def run(self, trials):
        for t in trials:
            shared = None
            if t.group is not None:
                if t.group not in self._shared:
                    self._shared[t.group] = simulate_task(t.config)
                    if not isinstance(self._shared[t.group], dict):
                        self.simulate_s += self._shared[t.group][2]
                shared = self._shared[t.group]
            yield t, trial_task(t.config, t.log, self.objective, shared)


class _DaskRunner:
    """One simulate task per group, one trial task per trial taking its group's
    scans as a future; results as they complete."""

    def __init__(self, client, objective):
        self.client = client
        self.objective = objective
        self._sim: dict = {}
        self._sim_seconds: dict = {}

    @property
    def simulate_s(self):
        return sum(self._sim_seconds.values())

    def run(self, trials):
        from distributed import as_completed

        futures = {}
        for t in trials:
            dep = None
            if t.group is not None:
                dep = self._sim.get(t.group)
                if dep is None:
                    dep = self._sim[t.group] = self.client.submit(simulate_task, t.config, pure=False)
            futures[self.client.submit(trial_task, t.config, t.log, self.objective, dep, pure=False)] = t
        for fut in as_completed(list(futures)):
            t = futures.pop(fut)
            if fut.status == "error":
                outcome = {"error": _one_line(fut.exception()), "seconds": 0.0}
            else:
                outcome = fut.result()
                if outcome.get("simulate_seconds") is not None:
                    self._sim_seconds[t.group] = outcome["simulate_seconds"]
            fut.release()
            yield t, outcome

    def close(self):
        for f in self._sim.values():
            f.release()
        self._sim.clear()


@contextmanager
def open_client(workers: int = 2, scheduler: str | None = None, security=None, dashboard: str | None = None,
                worker_log=None):
    """A Dask client (:func:`gradedge.experiments.tools.sweep.cluster.open_client`): to
    ``scheduler`` when given, else to a local cluster of ``workers`` processes of one
    thread each on 127.0.0.1 that opens no HTTP port unless ``dashboard`` is given;
    yields None for ``workers == 0`` (run in this process, Dask not needed); the local
    workers print into ``worker_log`` when given."""
    if scheduler is None and workers == 0:
        yield None
        return
    try:
        from gradedge.experiments.tools.sweep import cluster
    except ImportError as exc:
        if (exc.name or "").split(".")[0] not in ("distributed", "dask"):
            raise
        raise ImportError(f"gradedge sweep on Dask needs dask[distributed]: {EXTRA} (or --workers 0)") from None
    with cluster.open_client(workers, scheduler, security, dashboard, worker_log) as client:
        yield client


# --------------------------------------------------------------------------- the sweep
@dataclass(eq=False)
class SweepResult:
    """What :func:`run_sweep` did and wrote."""

    spec: SweepSpec
    out_dir: Path
    trials: list                    # the spec's trials (optuna: as asked)
    rows: dict                      # trial_id -> trials.csv row (str values) of the spec's trials
    summary: list                   # per point: {"point", "trials", "n_seeds", "n_ok", "n_error", "metrics"}
    best: dict | None               # the summary entry of the best point
    n_done: int                     # trials found done in trials.csv before the run
    n_run: int                      # trials run now
    n_errors: int                   # trials of the spec recorded as errors
    timings: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)


def run_sweep(spec: SweepSpec, out_dir, client=None, progress=None, on_start=None,
              retry_errors: bool = False, fresh: bool = False, notify=None, connect=None,
              figures: bool = True) -> SweepResult:
    """Run the trials of ``spec`` not yet in ``out_dir/trials.csv`` and write the results.

    Every trial of a grid or random sweep is resolved, and every scene (or log) of the
    spec read, before the folder is created; a bad one is a :class:`SweepError`.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : path
        The sweep's folder (created); rerunning into it resumes
        (:mod:`gradedge.experiments.tools.sweep.folder`: locked while the sweep runs;
        another objective is recomputed from the stored metrics).
    client : distributed.Client, optional
        Run the tasks on its cluster; None runs them in this process.
    progress : callable, optional
        Called with 1 for each trial finished.
    on_start : callable, optional
        Called once before any work as ``on_start(n_done, n_to_run)`` (for optuna the
        rows already in trials.csv, capped at the sweep's size: they are matched while
        the study is replayed).
    retry_errors : bool
        Also rerun the trials recorded as errors.
    fresh : bool
        Remove what an earlier sweep wrote into the folder first (start over).
    notify : callable, optional
        Called with one line for each thing a resume changed (an objective recomputed).
    figures : bool
        Draw the summary plots (``<metric>.png``, :func:`plot_summary`); False removes
        an earlier run's from the folder instead (they would not show this summary).
    connect : callable, optional
        Instead of ``client``: called with no argument once the folder is locked, cleared
        (``fresh``) and its resume checked, it returns a context manager that yields the
        client (:func:`open_client`), closed when the trials are done — so a spec or a
        folder that is refused starts no cluster, and what a local cluster writes into the
        folder (``workers.log``) is this sweep's.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    trials = expand_trials(spec) if spec.mode != "optuna" else None
    check_sources(spec, trials or (), load_scene=_scene)
    new = not os.path.lexists(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"cannot create {out}: {exc.strerror or exc}") from None
    try:
        with lock_folder(out):
            return _run_locked(spec, out, trials, client, progress, on_start, retry_errors, fresh, notify, t_start,
                               connect, figures)
    except ObjectiveMissing as exc:
        if new and not exc.recorded:  # a folder made for this sweep, holding no trial: it goes again
            shutil.rmtree(out, ignore_errors=True)
        raise


class ObjectiveMissing(SweepError):
    """The sweep's objective is no metric of a trial's ``metrics.json`` (known only then);
    ``recorded``: trials were already written to the folder (it is then kept)."""

    recorded = False


def _run_locked(spec, out, trials, client, progress, on_start, retry_errors, fresh, notify, t_start, connect,
                figures):
    """:func:`run_sweep` once the folder is locked."""
    if fresh:
        clear_folder(out)
    columns = trial_columns(spec)
    trials_path = out / "trials.csv"
    existing = read_trials(trials_path, columns)
    key = spec.objective
    for note in reconcile(spec, out, existing, columns, lambda m: _objective_value(m, key), _MISSING):
        if notify is not None:
            notify(note)
    write_record(out, spec)
    done = {k for k, r in existing.items() if r["status"] == "ok" or not retry_errors}
    stack = ExitStack()
    try:
        if connect is not None:  # only now: the folder is locked, cleared if asked, and the resume checked
            client = stack.enter_context(connect())
        runner = _DaskRunner(client, spec.objective) if client is not None else _LocalRunner(spec.objective)
        executor = _describe(client)  # now: a client connect() opened is closed before run.json is written
        file = TrialsFile(trials_path, columns)
    except BaseException:
        stack.close()
        raise
    rows = dict(existing)
    n_run = 0

    def execute(todo):
        nonlocal n_run
        for trial, outcome in runner.run(todo):
            if outcome.get("objective_missing"):
                missing = ObjectiveMissing(f"objective {spec.objective!r} is not a metric of metrics.json",
                                           file=spec.source)
                missing.recorded = bool(rows)
                raise missing
            rows[trial.trial_id] = file.append(trial, outcome)
            done.add(trial.trial_id)
            n_run += 1
            if progress is not None:
                progress(1)

    try:
        if spec.mode == "optuna":
            n_done = min(len(done), spec.n_trials)
            if on_start is not None:
                on_start(n_done, spec.n_trials - n_done)
            trials, n_done = _run_optuna(spec, execute, rows, done)
        else:
            todo = [t for t in trials if t.trial_id not in done]
            n_done = len(trials) - len(todo)
            if on_start is not None:
                on_start(n_done, len(todo))
            execute(todo)
    finally:
        file.close()
        if hasattr(runner, "close"):
            runner.close()
        stack.close()  # the cluster connect() opened, before the summary is written

    t_run = time.perf_counter() - t_start
    spec_rows = {t.trial_id: rows[t.trial_id] for t in trials if t.trial_id in rows}
    summary = summarise(spec, trials, spec_rows)
    best = best_point(spec, summary)
    files = {"trials": trials_path, "summary": out / "summary.csv", "spec": out / "spec.toml"}
    write_summary(files["summary"], spec, summary)
    with writing(files["spec"]):
        files["spec"].write_text(spec.text if spec.text is not None else dump_toml({"sweep": {"mode": spec.mode}}),
                                 encoding="utf-8")
    if best is not None:
        first = next(t for t in trials if t.point == best["point"])
        files["best"] = out / "best.toml"
        with writing(files["best"]):
            files["best"].write_text(dump_toml(first.config), encoding="utf-8")
    elif (out / "best.toml").exists():
        (out / "best.toml").unlink()
    if figures:
        files["plots"] = plot_summary(out, spec, summary)
    else:
        files["plots"] = []
        for metric in HEADLINE_METRICS:
            (out / f"{metric}.png").unlink(missing_ok=True)
    n_errors = sum(r["status"] == "error" for r in spec_rows.values())
    timings = {"run_s": t_run, "trials_s": sum(float(r["seconds"]) for r in spec_rows.values()),
               "simulate_s": runner.simulate_s, "total_s": time.perf_counter() - t_start}
    from gradedge.experiments.results import write_run_json

    with writing(out / "run.json"):
        write_run_json(out, timings, sweep={
            "mode": spec.mode, "keys": list(spec.keys), "seeds": list(spec.seeds), "trials": len(trials),
            "done_before": n_done, "ran": n_run, "errors": n_errors, "objective": spec.objective,
            "direction": spec.direction, "sampler_seed": spec.sampler_seed if spec.mode != "grid" else None,
            "batch": spec.batch if spec.mode == "optuna" else None, "executor": executor,
            "best": None if best is None else {"point": dict(best["point"]), **best["metrics"]["objective"]}})
    return SweepResult(spec, out, trials, spec_rows, summary, best, n_done, n_run, n_errors, timings, files)


def _describe(client) -> str:
    if client is None:
        return "in-process"
    try:
        n = len(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001
        n = "?"
    return f"dask {client.scheduler.address} ({n} workers)"


def _run_optuna(spec: SweepSpec, execute, rows: dict, done: set):
    """Ask ``batch`` points, run their trials (those not done), tell in the order asked."""
    try:
        import optuna
    except ImportError:
        raise ImportError(f"gradedge sweep with [sweep.optuna] needs optuna: {EXTRA}") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    dists = {}
    for p in spec.params:
        if p.choices is not None:
            dists[p.key] = optuna.distributions.CategoricalDistribution(p.choices)
        elif p.integer:
            dists[p.key] = optuna.distributions.IntDistribution(p.low, p.high, log=p.log)
        else:
            dists[p.key] = optuna.distributions.FloatDistribution(p.low, p.high, log=p.log)
    study = optuna.create_study(direction=spec.direction, sampler=optuna.samplers.TPESampler(seed=spec.sampler_seed))
    all_trials, listed, n_done, asked_total = [], set(), 0, 0
    done_before = set(done)
    while asked_total < spec.n:
        k = min(spec.batch, spec.n - asked_total)
        asked = [study.ask(dists) for _ in range(k)]
        asked_total += k
        batch = []
        for ot in asked:
            point = tuple((p.key, _python(ot.params[p.key])) for p in spec.params)
            batch.append([resolve_trial(spec, point, s) for s in spec.seeds])
        todo = []
        for ts in batch:
            for t in ts:
                if t.trial_id in listed:  # a point asked again: its trials ran already
                    continue
                listed.add(t.trial_id)
                all_trials.append(t)
                if t.trial_id in done_before:
                    n_done += 1
                elif t.trial_id not in done:
                    todo.append(t)
        execute(todo)
        for ot, ts in zip(asked, batch):
            vals = [parse_number(rows[t.trial_id]["objective"]) for t in ts
                    if t.trial_id in rows and rows[t.trial_id]["status"] == "ok"]
            if len(vals) == len(ts) and all(v is not None for v in vals):
                study.tell(ot, float(sum(vals)) / len(vals))
            else:
                study.tell(ot, state=optuna.trial.TrialState.FAIL)
    return all_trials, n_done


def _python(value):
    """numpy scalars (optuna hands some back) as Python values."""
    return value.item() if hasattr(value, "item") and not isinstance(value, (str, bytes)) else value
