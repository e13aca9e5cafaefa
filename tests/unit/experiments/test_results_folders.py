"""Results folders read back and cleaned up (issue 25, cases 2 and 13): which folder is a
complete result, and which temporary folders a run removes as stale."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from gradedge.experiments.results import TMP_PREFIX, RunDir, incomplete


def _dead_pid() -> int:
    """The pid of a process that has ended (reused only after the kernel wraps around)."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_stale_temporary_folders_of_ended_processes_are_removed(tmp_path):
    dead = tmp_path / f"{TMP_PREFIX}paper_outdoor_gradient-{_dead_pid()}-0123abcd"
    dead.mkdir()
    (dead / "metrics.json").write_text("{}")
    running = tmp_path / f"{TMP_PREFIX}x-{os.getpid()}-89abcdef"  # a process that is alive: in progress
    running.mkdir()
    other = tmp_path / f"{TMP_PREFIX}mine"  # not a run's name: not ours to remove
    other.mkdir()
    elsewhere = tmp_path / f"{TMP_PREFIX}y-{_dead_pid()}-fedcba98"  # another host sharing the folder writes it
    elsewhere.mkdir()
    (elsewhere / ".owner").write_text('{"host": "not-this-host.invalid", "pid": 1}')
    with RunDir(tmp_path, "new") as run:
        assert not dead.exists() and running.is_dir() and other.is_dir() and elsewhere.is_dir()
        assert run.path.is_dir() and (run.path / ".owner").is_file()
    assert running.is_dir() and other.is_dir() and run.final.is_dir()
    assert not (run.final / ".owner").exists()  # only a folder being written has an owner


def test_only_a_marked_folder_is_complete(tmp_path):
    assert "missing" in incomplete(tmp_path)
    (tmp_path / "run.json").write_text('{"complete": false}')
    assert 'expected "complete": true' in incomplete(tmp_path)
    (tmp_path / "run.json").write_text('[true]')
    assert 'expected "complete": true' in incomplete(tmp_path)
    (tmp_path / "run.json").write_text('{"complete": true}')
    assert incomplete(tmp_path) is None
    hidden = tmp_path / f"{TMP_PREFIX}x-1-00000000"
    hidden.mkdir()
    (hidden / "run.json").write_text('{"complete": true}')
    assert "temporary folder" in incomplete(hidden)
    link = tmp_path / "latest"
    link.symlink_to(hidden.name)
    assert "temporary folder" in incomplete(link)


def test_each_command_keeps_a_latest_of_its_own(tmp_path):
    # latest follows whatever ran last; latest-<kind> the last run of that command
    with RunDir(tmp_path, "paper_outdoor_gradient", kind="repeatability") as run:
        (run.path / "metrics.json").write_text("{}")
    first = run.final
    with RunDir(tmp_path, "compare_paper_outdoor", kind="compare") as other:
        (other.path / "compare.csv").write_text("")
    assert (tmp_path / "latest").resolve() == other.final.resolve()
    assert (tmp_path / "latest-compare").resolve() == other.final.resolve()
    assert (tmp_path / "latest-repeatability").resolve() == first.resolve()
    with RunDir(tmp_path, "no_kind") as plain:
        pass
    assert (tmp_path / "latest").resolve() == plain.final.resolve()
    assert (tmp_path / "latest-repeatability").resolve() == first.resolve()
    with pytest.raises(ValueError, match="kind must be a command's name"):
        RunDir(tmp_path, "x", kind="../up")


def test_a_failed_run_removes_the_out_folder_it_made_and_nothing_else(tmp_path):
    # every log error (a missing, empty or garbled log) once left an empty --out behind
    out = tmp_path / "new" / "results"
    with pytest.raises(RuntimeError):
        with RunDir(out, "x"):
            raise RuntimeError("the run failed")
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(RuntimeError):
        with RunDir(kept / "sub", "x"):
            raise RuntimeError("the run failed")
    assert os.listdir(tmp_path) == ["kept"] and os.listdir(kept) == []
    # one another run has written into meanwhile stays
    with pytest.raises(RuntimeError):
        with RunDir(out, "x"):
            (out / "other").mkdir()
            raise RuntimeError("the run failed")
    assert os.listdir(out) == ["other"]
    # an out whose mkdir fails part way leaves none of the parents it made
    from gradedge.experiments.results import ResultsError

    with pytest.raises(ResultsError, match="cannot write results to"):
        RunDir(tmp_path / "deep" / "a" / ("x" * 300), "x")
    assert not (tmp_path / "deep").exists()
    with RunDir(tmp_path / "ok", "x") as run:  # a finished run keeps its folders
        pass
    assert run.final.parent == tmp_path / "ok" and run.final.is_dir()


def test_a_log_that_cannot_be_read_leaves_no_folder(tmp_path, capsys):
    from gradedge.experiments import cli

    (tmp_path / "empty.log").write_text("", encoding="utf-8")
    out = tmp_path / "out"
    assert cli.main(["repeatability", "--log", str(tmp_path / "empty.log"), "--quiet", "--out", str(out)]) == 2
    assert "empty log" in capsys.readouterr().err and not out.exists()
