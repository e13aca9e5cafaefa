"""Runs on a Dask cluster (``--scheduler`` / ``--workers``): the same bytes as in one process.

``repeatability --log``, ``repeatability3d`` and ``compare`` on a real ``distributed``
scheduler with two workers in processes of their own (as a cluster is run: ``dask
scheduler`` and ``dask worker``), against the same command run here; the window tasks'
logic on both protocol paths through a client that runs each task at once in this
process; and the bad input (an unreachable scheduler, flags that exclude each other, a
source with nothing to distribute).
"""

from __future__ import annotations

import json

import pytest

from gradedge.experiments import cli
from tests.helpers import dask_processes

pytest.importorskip("distributed")

#: A quick table of the protocol on every run here: two windows of a scene, 2 × 2 cells.
SETS = ["--set", "protocol.draws=20", "--set", "protocol.bootstrap=100", "--set", "experiment.chance_draws=10"]


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """The address of a Dask scheduler with two single-threaded workers, each process its own."""
    with dask_processes(tmp_path_factory.mktemp("dask")) as address:
        yield address


@pytest.fixture(scope="module")
def short_log(fr079, tmp_path_factory):
    """The first 120 scans of fr079, written back as CARMEN: a few windows."""
    from gradedge.io import read_scans, write_carmen

    path = tmp_path_factory.mktemp("log") / "short.log"
    write_carmen(path, read_scans(fr079).scans[:120])
    return path


def _both(argv, tmp_path, capsys, address, files):
    """Run ``argv`` here and on the cluster; each of ``files`` of the two results folders."""
    out = {}
    for where, extra in (("here", []), ("cluster", ["--scheduler", address])):
        assert cli.main([*argv, *extra, "--quiet", "--out", str(tmp_path / where)]) == 0, capsys.readouterr().err
        out[where] = {f: (tmp_path / where / "latest" / f).read_bytes() for f in files}
    capsys.readouterr()
    return out["here"], out["cluster"]


def test_a_log_run_on_a_cluster_is_the_same_bytes_as_here(scheduler, short_log, tmp_path, capsys):
    here, there = _both(["repeatability", "--log", str(short_log), "--no-figures", *SETS], tmp_path, capsys,
                        scheduler, ("metrics.json", "features.csv", "windows.csv"))
    assert here == there
    m = json.loads(here["metrics.json"])
    assert m["repeatability"]["windows"] >= 2 and m["repeatability"]["headline"] is not None


def test_a_3d_run_on_a_cluster_is_the_same_bytes_as_here(scheduler, tmp_path, capsys):
    # the multi-beam path (a sensor preset) with the paper's one ring on a small scene: cheap
    here, there = _both(["repeatability3d", "--scene", "small", "--sensor", "paper", "--no-figures", *SETS],
                        tmp_path, capsys, scheduler, ("metrics.json", "summary.txt"))
    assert here == there
    m = json.loads(here["metrics.json"])
    assert m["dimension"] == 3 and m["repeatability"]["windows"] == 2 and m["repeatability"]["headline"] is not None


def test_a_2d_scene_run_on_a_cluster_is_the_same_bytes_as_here(scheduler, tmp_path, capsys):
    # the protocol's windows on the workers, the paper's count (the scene's truth) here
    here, there = _both(["repeatability", "--scene", "small", "--no-figures", *SETS], tmp_path, capsys, scheduler,
                        ("metrics.json", "features.csv"))
    assert here == there
    m = json.loads(here["metrics.json"])
    assert m["repeatability"]["windows"] == 2 and m["truth"]["own"]["recall"] is not None


def test_compare_on_a_cluster_is_the_same_table_as_here(scheduler, tmp_path, capsys):
    here, there = _both(["compare", "--scene", "small", "--detectors", "gradient,breakpoint", *SETS], tmp_path,
                        capsys, scheduler, ("compare.csv", "paired.csv"))
    assert here == there
    assert here["compare.csv"].decode().splitlines()[1].startswith("null,")


def test_compare_on_a_log_on_a_cluster_is_the_same_table_as_here(scheduler, tmp_path, capsys):
    import gradedge.io as gio
    from tests.integration.test_real import make_scans

    log = tmp_path / "room.log"  # each worker reads it: the same path on this machine
    gio.write_carmen(log, make_scans(), no_return_code=81.91)
    here, there = _both(["compare", "--log", str(log), "--detectors", "gradient,range_jump", *SETS], tmp_path, capsys,
                        scheduler, ("compare.csv", "paired.csv"))
    assert here == there
    rows = here["compare.csv"].decode().splitlines()[1:]
    assert [r.split(",")[0] for r in rows] == ["null", "gradient", "range_jump"]


class _Done:
    """A finished task's result, as a :class:`distributed.Future` gives it."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value

    def release(self):
        pass


class _Inline:
    """A client that runs each task as it is submitted, in this process (futures as arguments resolved)."""

    def scatter(self, data, hash=True):
        return [_Done(d) for d in data]

    def submit(self, fn, *args, pure=True):
        return _Done(fn(*(a.value if isinstance(a, _Done) else a for a in args)))

    def gather(self, futures):
        return [f.value for f in futures]


@pytest.mark.parametrize("kernel", ["c", "python"])
def test_the_window_tasks_give_a_local_runs_numbers_on_both_protocol_paths(kernel, monkeypatch, tmp_path):
    import gradedge.io as gio
    from gradedge.experiments.pipeline.experiment import run_experiment
    from gradedge.experiments.results import write_json
    from gradedge.experiments.run_config import RunConfig
    from gradedge.experiments.scoring import protocol
    from tests.integration.test_real import make_scans

    if kernel == "c" and not protocol.protocol_fast.built():
        pytest.skip("the protocol's extension is not built")
    monkeypatch.setattr(protocol, "KERNEL", kernel)
    log = tmp_path / "room.log"
    gio.write_carmen(log, make_scans(), no_return_code=81.91)
    run = RunConfig(log=str(log)).replace(experiment={"chance_draws": 5}, protocol={"draws": 10, "bootstrap": 50})
    for name, client in (("here", None), ("inline", _Inline())):
        result = run_experiment(run, client=client, variants=True)
        write_json(tmp_path / f"{name}.json", result.metrics())
    assert (tmp_path / "here.json").read_bytes() == (tmp_path / "inline.json").read_bytes()
    assert len(result.paper.windows) >= 2 and result.protocol.score.rows


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    from gradedge.experiments.tools.sweep import cluster
    from tests.integration.test_real import make_scans
    import gradedge.io as gio

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "0.5s")
    log = tmp_path / "room.log"
    gio.write_carmen(log, make_scans(12), no_return_code=81.91)
    assert cli.main(["repeatability", "--log", str(log), "--scheduler", "tcp://127.0.0.1:1", "--quiet",
                     "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gradedge: error: ") and "127.0.0.1:1" in err and err.count("\n") == 1, err
    assert not (tmp_path / "a").exists()  # refused before a results folder was made


@pytest.mark.parametrize("argv, words", [
    (["repeatability", "--scene", "small", "--set", "protocol.enabled=false", "--workers", "2"],
     "a 2-D scene without the protocol is one window"),
    (["repeatability", "--scene", "small", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "give one of them"),
    (["repeatability", "--scene", "small", "--security", "x.toml"], "--security is for a Dask cluster"),
    (["compare", "--scene", "small", "--workers", "-1"], "--workers must be >= 0"),
])
def test_cluster_flags_that_cannot_apply_are_refused(argv, words, tmp_path, capsys):
    assert cli.main([*argv, "--quiet", "--out", str(tmp_path)]) == 2
    assert words in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["repeatability", "--scene", "small", "--no-figures"],
    ["compare", "--scene", "small", "--detectors", "gradient"],
    ["compare", "--log", "LOG", "--detectors", "gradient"],
    ["sweep", "--scene", "small", "--grid", "detector.gate=4,9"],
], ids=["repeatability", "compare-scene", "compare-log", "sweep"])
def test_more_local_workers_than_the_machine_runs_is_one_line_before_anything_starts(argv, tmp_path, capsys,
                                                                                       monkeypatch, request):
    # a typo's --workers 100000 once started a cluster that grew to gigabytes while it started,
    # and a cluster that is starting holds SIGINT and SIGTERM back until it has started
    from gradedge.experiments import cpus
    from gradedge.experiments.tools.sweep import cluster

    monkeypatch.setattr(cpus, "usable_cpus", lambda: 2)
    monkeypatch.setattr(cluster, "local_cluster", lambda *a, **k: pytest.fail("a cluster was started"))
    argv = [str(request.getfixturevalue("fr079")) if a == "LOG" else a for a in argv]
    out = tmp_path / "out"
    assert cli.main([*argv, "--workers", "9", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--workers 9: this machine runs at most 8 worker processes" in err, err
    assert "--scheduler ADDRESS" in err and not out.exists()
    assert cpus.check_local_processes(8) == 8  # the bound itself is allowed
