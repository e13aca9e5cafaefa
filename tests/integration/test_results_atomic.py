"""Results folders are complete or absent (issue 14): checked before computing, written
under a temporary name, renamed into place, ``latest`` re-pointed last and atomically."""

import errno
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from gradedge.experiments import cli, results
from gradedge.experiments.results import ResultsError, ResultsWarning, RunDir

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--scene", "small", "--set", "experiment.chance_draws=3", "--no-figures", "--quiet"]


def _entries(out: Path) -> list[str]:
    """Everything in ``out``, hidden names included."""
    return sorted(p.name for p in out.iterdir()) if out.exists() else []


def _results(out: Path) -> list[Path]:
    """Folders that look like results (a visible name, not latest)."""
    return sorted(p for p in out.iterdir() if p.is_dir() and not p.is_symlink() and not p.name.startswith("."))


def _old_result(out: Path) -> Path:
    """A previous run's folder with ``latest`` on it."""
    old = out / "20000101-000000_old"
    old.mkdir(parents=True)
    (old / "run.json").write_text('{"complete": true}\n')
    os.symlink(old.name, out / "latest")
    return old


class _Called(Exception):
    pass


# --------------------------------------------------------------------------- unwritable --out: before computing
def _not_a_folder(tmp_path) -> Path:
    """An --out that cannot be created (under a regular file): fails even for root."""
    (tmp_path / "file").write_text("x")
    return tmp_path / "file" / "results"


@pytest.mark.parametrize("argv, target", [
    (["repeatability", *SMALL], "gradedge.experiments.pipeline.scene_run.run_repeatability"),
    (["repeatability", "--log", "no-such.log", "--quiet"], "gradedge.experiments.pipeline.log_run.run_log_repeatability"),
    (["compare", "--scene", "small", "--detectors", "gradient", "--quiet"], "gradedge.experiments.tools.compare.compare_scene"),
    (["compare", "--log", "no-such.log", "--quiet"], "gradedge.experiments.tools.compare.compare_log"),
    (["detect", "no-such.log", "--quiet"], "gradedge.experiments.pipeline.log_detection.detect_log"),
    (["figures", "--quiet"], "gradedge.experiments.viz.figures_run.make_figures"),
])
def test_unwritable_out_fails_before_computing(tmp_path, monkeypatch, capsys, argv, target):
    calls = []
    monkeypatch.setattr(target, lambda *a, **k: calls.append(1))
    code = cli.main([*argv, "--out", str(_not_a_folder(tmp_path))])
    err = capsys.readouterr().err
    assert code == 2 and calls == []
    assert err.startswith("gradedge: error: cannot write results to") and err.count("\n") == 1


def test_unwritable_out_detect_npz_before_detecting(tmp_path, monkeypatch, capsys):
    import gradedge as ge

    scan = tmp_path / "s.npz"
    assert cli.main(["scan", "--scene", "small", "--out", str(scan)]) == 0
    calls = []
    monkeypatch.setattr(ge, "detect_scan", lambda *a, **k: calls.append(1))
    assert cli.main(["detect", str(scan), "--out", str(_not_a_folder(tmp_path))]) == 2
    assert calls == [] and "cannot write results to" in capsys.readouterr().err


def test_read_only_out(tmp_path):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        if os.access(out, os.W_OK):
            pytest.skip("running as root: permissions do not stop writes")
        with pytest.raises(ResultsError, match="cannot write results to"):
            RunDir(out, "x")
    finally:
        out.chmod(0o700)


# --------------------------------------------------------------------------- failures leave nothing
def test_failing_figures_run_leaves_nothing(tmp_path, capsys):
    old = _old_result(tmp_path)
    assert cli.main(["figures", "--seed", "-1", "--quiet", "--out", str(tmp_path)]) == 2
    assert "gradedge: error:" in capsys.readouterr().err
    assert _entries(tmp_path) == [old.name, "latest"]
    assert os.readlink(tmp_path / "latest") == old.name


def test_full_disk_mid_write_leaves_no_truncated_metrics(tmp_path, monkeypatch, capsys):
    old = _old_result(tmp_path)
    real_write_json = results.write_json

    def write_json(path, data):
        if Path(path).name == "metrics.json":
            Path(path).write_text('{"scene": "sm')  # what a full disk leaves
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_write_json(path, data)

    monkeypatch.setattr(results, "write_json", write_json)
    assert cli.main(["repeatability", *SMALL, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err and err.count("\n") == 1
    assert _entries(tmp_path) == [old.name, "latest"]
    assert os.readlink(tmp_path / "latest") == old.name


def test_keyboard_interrupt_mid_write_leaves_nothing(tmp_path, monkeypatch, capsys):
    old = _old_result(tmp_path)
    import gradedge.experiments.scoring.metrics
    from gradedge import experiments

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(experiments.scoring.metrics, "write_features_csv", interrupted)
    assert cli.main(["repeatability", *SMALL, "--out", str(tmp_path)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert _entries(tmp_path) == [old.name, "latest"]
    assert os.readlink(tmp_path / "latest") == old.name


def test_interrupted_figures_process_leaves_nothing(tmp_path):
    """SIGINT to a real ``gradedge figures`` while it draws: no folder, latest untouched."""
    import signal
    import time

    old = _old_result(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "gradedge.experiments.cli", "figures", "--quiet", "--out", str(tmp_path)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            # a background shell starts us with SIGINT ignored, which a child inherits
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # Signal once drawing has started (a PNG in the temp folder): a SIGINT during the simulation's
    # pybullet ray batches is sometimes lost (the run then completes), which is not what this tests.
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        tmp = [p for p in tmp_path.glob(".tmp-figures-*")]
        if tmp and any(tmp[0].glob("*.png")):
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal arrived")
    assert proc.returncode == 130, err
    assert _entries(tmp_path) == [old.name, "latest"]
    assert os.readlink(tmp_path / "latest") == old.name


def test_rundir_exception_removes_temp_folder(tmp_path):
    with pytest.raises(RuntimeError):
        with RunDir(tmp_path, "x") as run:
            (run.path / "metrics.json").write_text("{}")
            assert run.path.parent == tmp_path and run.path.name.startswith(f".tmp-x-{os.getpid()}-")
            assert _results(tmp_path) == []  # nothing visible while running
            raise RuntimeError("boom")
    assert _entries(tmp_path) == [] and run.final is None


# --------------------------------------------------------------------------- latest
@pytest.mark.parametrize("kind", ["file", "dir"])
def test_latest_that_is_not_a_symlink_is_left_alone(tmp_path, capsys, kind):
    latest = tmp_path / "latest"
    if kind == "file":
        latest.write_text("mine")
    else:
        latest.mkdir()
        (latest / "keep").write_text("mine")
    assert cli.main(["repeatability", *SMALL, "--out", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    assert not latest.is_symlink()
    assert (latest if kind == "file" else latest / "keep").read_text() == "mine"
    assert "gradedge: warning:" in err and "is not a symlink" in err
    (run,) = [p for p in _results(tmp_path) if p.name != "latest"]
    assert json.loads((run / "run.json").read_text())["complete"] is True
    assert str(run) in out


def test_latest_moves_to_each_new_run(tmp_path):
    with RunDir(tmp_path, "a") as a:
        (a.path / "f").write_text("1")
    with RunDir(tmp_path, "b") as b:
        (b.path / "f").write_text("2")
    assert os.readlink(tmp_path / "latest") == b.final.name
    assert (tmp_path / "latest" / "f").read_text() == "2"
    assert not any(n.startswith(".") for n in _entries(tmp_path))  # no temp folder or link left


def test_warning_class(tmp_path):
    (tmp_path / "latest").write_text("x")
    with pytest.warns(ResultsWarning, match="not a symlink"):
        with RunDir(tmp_path, "a") as run:
            pass
    assert json.loads((run.final / "run.json").read_text())["complete"] is True  # marker even with no run.json


# --------------------------------------------------------------------------- unique names
def test_same_second_gets_suffixes(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "_stamp", lambda: "20250101-000000")
    finals = []
    for _ in range(3):
        with RunDir(tmp_path, "x") as run:
            (run.path / "f").write_text("")
        finals.append(run.final.name)
    assert finals == ["20250101-000000_x", "20250101-000000_x-2", "20250101-000000_x-3"]


def test_concurrent_commits_same_second_distinct(tmp_path, monkeypatch):
    monkeypatch.setattr(results, "_stamp", lambda: "20250101-000000")
    opened = [RunDir(tmp_path, "x").__enter__() for _ in range(8)]
    for i, run in enumerate(opened):
        (run.path / "i").write_text(str(i))
    barrier = threading.Barrier(len(opened))
    errors = []

    def commit(run):
        barrier.wait()
        try:
            run.__exit__(None, None, None)
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=commit, args=(r,)) for r in opened]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    finals = {r.final for r in opened}
    assert len(finals) == 8
    assert sorted((f / "i").read_text() for f in finals) == [str(i) for i in range(8)]
    assert (tmp_path / "latest").resolve() in {f.resolve() for f in finals}


def test_parallel_processes_same_out(tmp_path):
    """4 runs at once into one --out: all succeed, 4 complete folders, latest on one of them."""
    out = tmp_path / "same"
    cmd = [sys.executable, "-m", "gradedge.experiments.cli", "repeatability", *SMALL, "--out", str(out)]
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(4)]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, [e for _, e in outputs]
    runs = _results(out)
    assert len(runs) == 4 and all(r.name.endswith("_small_gradient") or "_small_gradient-" in r.name for r in runs)
    for r in runs:
        assert json.loads((r / "run.json").read_text())["complete"] is True
        assert (r / "metrics.json").is_file() and (r / "features.csv").is_file()
    assert (out / "latest").is_symlink() and (out / "latest").resolve() in {r.resolve() for r in runs}
    assert sorted(o.rsplit("results: ", 1)[1].strip() for o, _ in outputs) == sorted(str(r) for r in runs)
    assert _entries(out) == sorted([r.name for r in runs] + ["latest", "latest-repeatability"])  # no temp folders


# --------------------------------------------------------------------------- scan --out
def test_scan_refuses_existing_file_force_overwrites(tmp_path, capsys):
    path = tmp_path / "s.npz"
    path.write_bytes(b"precious")
    assert cli.main(["scan", "--scene", "small", "--out", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"gradedge: error: {path} exists; use --force to overwrite it\n"
    assert path.read_bytes() == b"precious"
    assert cli.main(["scan", "--scene", "small", "--out", str(path), "--force"]) == 0
    from gradedge.experiments.sources.scanfile import load_scan

    assert len(load_scan(path)) == 1440
    assert _entries(tmp_path) == ["s.npz"]  # no temp file left


def test_scan_existing_without_suffix(tmp_path, capsys):
    (tmp_path / "s.npz").write_bytes(b"precious")
    assert cli.main(["scan", "--scene", "small", "--out", str(tmp_path / "s")]) == 2
    assert (tmp_path / "s.npz").read_bytes() == b"precious"


@pytest.mark.parametrize("force", [False, True])
def test_scan_out_naming_a_folder_is_refused_in_one_line(tmp_path, capsys, force):
    # it once wrote the folder's name plus .npz beside the folder, exit 0
    (tmp_path / "d").mkdir()
    assert cli.main(["scan", "--scene", "small", "--out", str(tmp_path / "d"), *(["--force"] if force else [])]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{tmp_path / 'd'} is a folder: name the scan file" in err, err
    assert _entries(tmp_path) == ["d"] and not any((tmp_path / "d").iterdir())


def test_scan_write_failure_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    import numpy as np

    def savez(fh, **data):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(np, "savez_compressed", savez)
    assert cli.main(["scan", "--scene", "small", "--out", str(tmp_path / "s.npz")]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert _entries(tmp_path) == []


def test_folder_names_are_portable(tmp_path):
    # A plugin detector's name (module:Class) and other unsafe characters become "_";
    # the names of built-in runs are unchanged.
    from gradedge.experiments.results import RunDir

    for name, want in (("paper_outdoor_gradient", "paper_outdoor_gradient"),
                       ("small_myplugins:Never", "small_myplugins_Never"),
                       ("compare_a/b\\c d*?<>|\"", "compare_a_b_c_d______"),
                       (".hidden", "run.hidden"), ("", "run")):
        with RunDir(tmp_path, name) as run:
            assert ":" not in run.path.name
            (run.path / "x.txt").write_text("x")
        assert run.final.name.endswith("_" + want), run.final.name
        assert run.final.parent == tmp_path
