"""A ``gradedge repeatability`` killed while its figure workers draw (issue 25, case 13):
no process of it outlives it, SIGTERM is handled like SIGINT (exit 143, one line, no
folder), and a later run removes the temporary folder a SIGKILL left (the rule that
picks stale folders: ``tests/unit/experiments/test_results_folders.py``).

Processes are read from ``/proc`` (Linux): psutil is not a dependency.
"""

from __future__ import annotations

import os
import signal
import subprocess
import textwrap
import sys
import time
from pathlib import Path

import pytest

from gradedge.experiments.results import TMP_PREFIX
from gradedge.experiments.viz.figure_jobs import WORKERS_ENV, figure_workers

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists() or figure_workers(2) == 0,
                                reason="needs /proc (Linux), 2 usable cores and the forkserver start method")

#: A plugin detector that is ``gradient`` until the run has handed pose 0's figures to
#: its workers (the thread that submits them exists), and then holds the run (sleeps)
#: for the test to kill it while the workers exist.
HELD = '''
import math, threading, time

import gradedge as ge


def held(angle_increment, gate=16.0, range_min=0.0, range_max=math.inf):
    if any(t.name.startswith("gradedge-figures") for t in threading.enumerate()):
        time.sleep(300)
    return ge.make_detector("gradient", angle_increment, gate=gate, range_min=range_min, range_max=range_max)
'''


def _stat(pid: int):
    """(state, parent pid) of ``pid`` from /proc, or None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1])


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")  # a zombie has exited (its parent has yet to reap it)


def _descendants(root: int) -> dict[int, int]:
    """pid -> parent pid of every live process below ``root``."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            st = _stat(int(entry))
            if st is not None and st[0] not in ("Z", "X"):
                parents[int(entry)] = st[1]
    found, grew = {}, True
    while grew:
        grew = False
        for pid, ppid in parents.items():
            if pid not in found and (ppid == root or ppid in found):
                found[pid] = ppid
                grew = True
    return found


def _command(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return "?"


def _gradedge(out: Path, *extra) -> list[str]:
    return [sys.executable, "-m", "gradedge.experiments.cli", "repeatability", "--scene", "small", "--quiet",
            "--set", "experiment.chance_draws=5", "--out", str(out), *extra]


def _env(tmp_path: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env[WORKERS_ENV] = "2"
    return env


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_killed_run_leaves_no_process_and_its_folder_goes(tmp_path, sig):
    (tmp_path / "held_detector.py").write_text(HELD, encoding="utf-8")
    out = tmp_path / "out"
    # its own session: if this test fails, the finally below kills what is left by group
    # stderr to a file, not a pipe: an orphan holding the pipe would keep a read of it waiting
    stderr = tmp_path / "stderr.txt"
    with open(stderr, "wb") as sink:
        proc = subprocess.Popen(_gradedge(out, "--detector", "held_detector:held"), cwd=tmp_path,
                                env=_env(tmp_path), stdout=subprocess.DEVNULL, stderr=sink, start_new_session=True)
    try:
        # Wait until a figure worker exists: a child of the forkserver, a child of the run.
        deadline, tree = time.monotonic() + 90, {}
        while proc.poll() is None and time.monotonic() < deadline:
            tree = _descendants(proc.pid)
            servers = {pid for pid, ppid in tree.items() if ppid == proc.pid and "forkserver" in _command(pid)}
            if any(ppid in servers for ppid in tree.values()):
                break
            time.sleep(0.05)
        else:
            pytest.fail(f"no figure worker appeared (exit {proc.poll()}): {stderr.read_text()[-2000:]}")
        assert len(tree) >= 3, tree  # resource tracker, forkserver, worker(s)
        os.kill(proc.pid, sig)
        proc.wait(timeout=60)
        err = stderr.read_text()
        if sig == signal.SIGTERM:
            assert proc.returncode == 143 and err == "gradedge: terminated (SIGTERM)\n", (proc.returncode, err)
            assert not out.exists() or not list(out.iterdir()), list(out.iterdir())  # cleaned up like SIGINT
        else:
            assert proc.returncode == -signal.SIGKILL
            assert [p.name[:len(TMP_PREFIX)] for p in out.iterdir()] == [TMP_PREFIX]  # the folder it left
        # Every process the run started ends with it (a worker's watchdog polls every 0.2 s).
        deadline = time.monotonic() + 15
        while any(_alive(pid) for pid in tree) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = {pid: _command(pid)[:120] for pid in tree if _alive(pid)}
        assert not left, f"outlived the killed run: {left}"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except OSError:
            pass
        proc.wait(timeout=30)
    # The next run into the same folder removes what a killed one left.
    done = subprocess.run(_gradedge(out, "--no-figures"), cwd=tmp_path, env=_env(tmp_path), capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    links = ("latest", "latest-repeatability")
    assert sorted(p.name for p in out.iterdir() if p.name not in links) == [os.readlink(out / "latest")]
    assert os.readlink(out / "latest-repeatability") == os.readlink(out / "latest")


def test_a_ctrl_c_inside_a_gc_callback_still_interrupts_with_no_traceback():
    # Python cannot raise a KeyboardInterrupt out of a gc callback (Dask's runs after each
    # collection): it prints "Exception ignored" and goes on.  The program's unraisable
    # hook sends the signal again, which then interrupts the code it returns to.
    code = textwrap.dedent("""
        import gc, os, signal, sys, time
        from gradedge.experiments import cli
        cli._starting()
        fired = []
        def callback(phase, info):
            if phase == "start" and not fired:
                fired.append(1)
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)  # the handler runs here, inside the callback
        gc.callbacks.append(callback)
        try:
            gc.collect()
            # the hook sends it again 10 ms later; on a loaded machine that may take longer,
            # so wait up to 30 s rather than a fixed second (it once printed "not interrupted")
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                time.sleep(0.001)
            print("not interrupted")
        except KeyboardInterrupt:
            print("interrupted")
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == "interrupted" and proc.stderr == "", proc.stderr


@pytest.mark.parametrize("raised,code,line", [("KeyboardInterrupt", 130, "gradedge: interrupted"),
                                              ("Terminated", 143, "gradedge: terminated (SIGTERM)")])
def test_a_ctrl_c_or_sigterm_while_the_arguments_are_parsed_is_one_line(raised, code, line, monkeypatch, capsys):
    # a Ctrl-C 0.25 s into a sweep once landed in argparse, before the command's own handler:
    # a traceback and exit -2 where every later moment gives one line and 130
    from gradedge.experiments import cli

    def parser(*a, **k):
        raise KeyboardInterrupt if raised == "KeyboardInterrupt" else cli.Terminated

    monkeypatch.setattr(cli, "build_parser", parser)
    monkeypatch.setattr(cli, "_starting", lambda: None)  # the test process keeps its own handlers
    monkeypatch.setattr(cli, "_exiting", lambda: None)
    monkeypatch.setattr(sys, "argv", ["gradedge", "sweep", "--scene", "small"])
    assert cli.main() == code
    out, err = capsys.readouterr()
    assert out == "" and err == line + "\n"
