"""The repeatability run's figures in worker processes (gradedge.experiments.viz.figure_jobs): the
same bytes as drawn in the main process, and the serial fallbacks."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pytest

from gradedge.experiments import cli
from gradedge.experiments.viz import figure_jobs
from gradedge.experiments.config import ExperimentConfig
from gradedge.experiments.viz.figure_jobs import FigureWorkersError, RepeatabilityFigures, figure_pool, figure_workers
from gradedge.experiments.viz.figure_output import FigureOptions
from gradedge.experiments.viz.plots import REPEATABILITY_FIGURES, save_repeatability_figures
from gradedge.experiments.pipeline.scene_run import run_repeatability

OPTIONS = FigureOptions(dpi=60)  # small files: the bytes are compared, not looked at
needs_workers = pytest.mark.skipif(figure_workers(2) == 0,
                                   reason="needs 2 usable cores and the forkserver start method")


@pytest.fixture(scope="module")
def small_result():
    return run_repeatability(ExperimentConfig(scene="small", chance_draws=5))


def _files(folder) -> dict:
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir())}


@needs_workers
def test_workers_write_the_same_bytes_as_the_main_process(small_result, tmp_path):
    (tmp_path / "main").mkdir()
    (tmp_path / "pool").mkdir()
    serial = save_repeatability_figures(small_result, tmp_path / "main", OPTIONS)
    with figure_pool(2) as pool:
        assert pool is not None
        figures = RepeatabilityFigures(tmp_path / "pool", OPTIONS, pool)
        figures.submit_rest(small_result)
        paths = figures.finish(small_result)
    assert figures.drawn_in == {stem: "worker" for stem in REPEATABILITY_FIGURES}
    assert [p.name for p in paths] == [p.name for p in serial] == [s + ".png" for s in REPEATABILITY_FIGURES]
    assert _files(tmp_path / "pool") == _files(tmp_path / "main")


@needs_workers
def test_cli_figures_from_workers_equal_the_serial_run(tmp_path, capsys, monkeypatch):
    drawn = []
    finish = RepeatabilityFigures.finish

    def recording_finish(self, result):
        paths = finish(self, result)
        drawn.append(dict(self.drawn_in))
        return paths

    monkeypatch.setattr(RepeatabilityFigures, "finish", recording_finish)
    argv = ["repeatability", "--scene", "small", "--quiet", "--set", "experiment.chance_draws=5", "--dpi", "60"]
    monkeypatch.setenv(figure_jobs.WORKERS_ENV, "0")
    assert cli.main(argv + ["--out", str(tmp_path / "serial")]) == 0, capsys.readouterr().err
    monkeypatch.delenv(figure_jobs.WORKERS_ENV)
    assert cli.main(argv + ["--out", str(tmp_path / "workers")]) == 0, capsys.readouterr().err
    assert drawn == [{s: "main" for s in REPEATABILITY_FIGURES}, {s: "worker" for s in REPEATABILITY_FIGURES}]
    serial, workers = _files(tmp_path / "serial" / "latest"), _files(tmp_path / "workers" / "latest")
    del serial["run.json"], workers["run.json"]  # timings
    assert set(serial) == {"config.toml", "metrics.json", "features.csv"} | {s + ".png" for s in REPEATABILITY_FIGURES}
    assert serial == workers


def test_the_computation_knows_nothing_of_figures():
    """A run is computed whole before anything is drawn: computing it imports no plotting
    code (matplotlib, gradedge.experiments.viz), so no figure can be started inside it."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from gradedge.experiments.pipeline.experiment import run_experiment\n"
            "from gradedge.experiments.run_config import load_run_config\n"
            "run_experiment(load_run_config(None, ['experiment.chance_draws=3'], scene='small'))\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'"
            " or m.startswith('gradedge.experiments.viz')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_serial_when_asked(monkeypatch):
    monkeypatch.setenv(figure_jobs.WORKERS_ENV, "0")
    assert figure_workers() == 0
    with figure_pool() as pool:
        assert pool is None
    monkeypatch.delenv(figure_jobs.WORKERS_ENV)
    assert figure_workers(0) == 0


def test_serial_without_forkserver_or_a_second_core(monkeypatch):
    monkeypatch.setattr(figure_jobs, "usable_cpus", lambda: 2)
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["fork", "forkserver", "spawn"])
    assert figure_workers(2) == 2 and figure_workers(5) == 2
    monkeypatch.setattr(figure_jobs, "usable_cpus", lambda: 1)
    assert figure_workers(2) == 0
    monkeypatch.setattr(figure_jobs, "usable_cpus", lambda: 8)
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])  # Windows
    assert figure_workers(2) == 0


@pytest.mark.parametrize("value", ["two", "-1", "1.5"])
def test_a_bad_worker_count_is_one_error_line(value, monkeypatch, tmp_path, capsys):
    monkeypatch.setenv(figure_jobs.WORKERS_ENV, value)
    with pytest.raises(FigureWorkersError, match=figure_jobs.WORKERS_ENV):
        figure_workers()
    code = cli.main(["repeatability", "--scene", "small", "--quiet", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and figure_jobs.WORKERS_ENV in err and "whole number" in err
    assert list(tmp_path.iterdir()) == []  # refused before any results folder


def test_serial_when_the_pool_cannot_start(monkeypatch):
    monkeypatch.setattr(figure_jobs, "figure_workers", lambda workers=None: 2)

    def refuse(*args, **kwargs):
        raise OSError("no processes here")

    monkeypatch.setattr(figure_jobs, "ProcessPoolExecutor", refuse)
    with figure_pool() as pool:
        assert pool is None


class _DeadPool:
    """A pool whose workers died: every future fails with BrokenProcessPool."""

    def __init__(self, error=BrokenProcessPool("a worker died")):
        self.error = error
        self.submitted = []

    def submit(self, fn, *args):
        self.submitted.append(fn.__name__)
        future = Future()
        future.set_exception(self.error)
        return future


def test_a_figure_whose_worker_died_is_drawn_in_the_main_process(small_result, tmp_path):
    (tmp_path / "main").mkdir()
    (tmp_path / "dead").mkdir()
    save_repeatability_figures(small_result, tmp_path / "main", OPTIONS)
    pool = _DeadPool()
    figures = RepeatabilityFigures(tmp_path / "dead", OPTIONS, pool)
    figures.submit_rest(small_result)
    figures.finish(small_result)
    assert len(pool.submitted) == len(REPEATABILITY_FIGURES)
    assert figures.drawn_in == {stem: "main" for stem in REPEATABILITY_FIGURES}
    assert _files(tmp_path / "dead") == _files(tmp_path / "main")


class _RefusingPool:
    """A pool that cannot take a figure: ``submit`` itself raises (a broken pool, a
    shut-down one, a forkserver that died while forking a worker)."""

    def __init__(self, error):
        self.error = error

    def submit(self, fn, *args):
        raise self.error


def _figure_threads():
    import threading

    return [t for t in threading.enumerate() if t.name.startswith("gradedge-figures")]


@pytest.mark.parametrize("error", [BrokenProcessPool("broken"), RuntimeError("shut down"), EOFError("server gone")])
def test_figures_the_pool_refuses_are_drawn_in_the_main_process(error, small_result, tmp_path):
    (tmp_path / "main").mkdir()
    (tmp_path / "refused").mkdir()
    save_repeatability_figures(small_result, tmp_path / "main", OPTIONS)
    figures = RepeatabilityFigures(tmp_path / "refused", OPTIONS, _RefusingPool(error))
    figures.submit_rest(small_result)
    figures.finish(small_result)
    assert figures.drawn_in == {stem: "main" for stem in REPEATABILITY_FIGURES}
    assert _files(tmp_path / "refused") == _files(tmp_path / "main")
    assert _figure_threads() == []


def test_cancel_raises_nothing_and_leaves_no_thread(small_result, tmp_path):
    # cancel() runs on the way out of a failed run: neither a pool that refuses nor one
    # whose workers died may replace that error, and the submitting thread ends.
    for pool in (_RefusingPool(EOFError("server gone")), _DeadPool()):
        figures = RepeatabilityFigures(tmp_path, OPTIONS, pool)
        figures.submit_rest(small_result)
        assert any(sub is not None for _f, _a, sub in figures._jobs.values())
        figures.cancel()
        assert _figure_threads() == []


def test_a_figure_that_fails_in_a_worker_is_an_error(small_result, tmp_path):
    figures = RepeatabilityFigures(tmp_path, OPTIONS, _DeadPool(ValueError("bad figure")))
    with pytest.raises(ValueError, match="bad figure"):
        figures.finish(small_result)


@needs_workers
def test_a_run_that_fails_after_its_figures_started_leaves_nothing(tmp_path, capsys, monkeypatch):
    import gradedge.experiments.scoring.metrics as scoring

    submitted = []
    submit_rest = RepeatabilityFigures.submit_rest

    def recording_submit_rest(self, result):
        submit_rest(self, result)
        submitted.extend(part for part, (_f, _a, future) in self._jobs.items() if future is not None)

    def fails(*args, **kwargs):
        raise ValueError("features.csv failed")

    monkeypatch.setattr(RepeatabilityFigures, "submit_rest", recording_submit_rest)
    monkeypatch.setattr(scoring, "write_features_csv", fails)
    code = cli.main(["repeatability", "--scene", "small", "--quiet", "--dpi", "60", "--out", str(tmp_path)])
    assert code == 2 and "features.csv failed" in capsys.readouterr().err
    assert set(submitted) == set(REPEATABILITY_FIGURES)  # in the workers when it failed
    assert list(tmp_path.iterdir()) == []  # no results folder, no temporary one


def test_no_pool_inside_a_multiprocessing_child(monkeypatch):
    monkeypatch.setattr(figure_jobs, "usable_cpus", lambda: 2)
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["forkserver"])
    monkeypatch.setattr(multiprocessing, "parent_process", lambda: object())
    assert figure_workers(2) == 0
