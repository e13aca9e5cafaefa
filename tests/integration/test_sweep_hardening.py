"""gradedge sweep against bad folders and specs: a changed spec on resume, a bad point,
a huge spec, two sweeps into one folder, ports, unreadable and unwritable files, TLS."""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gradedge.experiments import cli
from gradedge.experiments.tools.sweep.spec import MAX_TRIALS, SweepError, load_spec
from tests.integration.test_sweep import GRID, read_rows as _rows, write_spec as _spec  # the spec both files run


def _sweep(spec, out, *extra):
    # no summary plots: what these tests look at is the folder's trials and records
    return cli.main(["sweep", str(spec), "--workers", "0", "--out", str(out), "--quiet", "--no-figures", *extra])


def _one_line(err):
    assert err.count("\n") == 1 and err.startswith("gradedge: error: "), err
    return err


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished grid sweep of GRID (its default objective, repeatability.headline.kappa)."""
    tmp = tmp_path_factory.mktemp("finished")
    spec = _spec(tmp, GRID)
    assert _sweep(spec, tmp / "out") == 0
    return tmp / "out"


# --------------------------------------------------------------------------- 1: a changed spec on resume
MINIMIZE_PRECISION = GRID.replace('set = [', 'best = "truth.precision"\ndirection = "minimize"\nset = [')


def test_resume_with_another_objective_recomputes_it_from_the_stored_metrics(finished, tmp_path, capsys):
    out = tmp_path / "resumed"
    shutil.copytree(finished, out)
    spec = _spec(tmp_path, MINIMIZE_PRECISION)
    assert _sweep(spec, out) == 0
    text = capsys.readouterr().out
    assert "4 done, 0 to run" in text
    assert "the objective changed ('repeatability.headline.kappa' -> 'truth.precision'): recomputed" in text
    assert "direction changed (maximize -> minimize)" in text
    rows = _rows(out / "trials.csv")
    assert len(rows) == 4 and all(r["objective"] == r["truth.precision"] for r in rows)
    # what a fresh run of the new spec gives
    assert _sweep(spec, tmp_path / "fresh") == 0
    capsys.readouterr()
    for name in ("summary.csv", "best.toml"):
        assert (out / name).read_text() == (tmp_path / "fresh" / name).read_text(), name


def test_resume_with_another_objective_and_no_stored_metrics_refuses(finished, tmp_path, capsys):
    out = tmp_path / "old"
    out.mkdir()
    shutil.copy(finished / "trials.csv", out / "trials.csv")  # a folder of before metrics.jsonl
    spec = _spec(tmp_path, MINIMIZE_PRECISION)
    before = (out / "trials.csv").read_bytes()
    assert _sweep(spec, out) == 2
    err = _one_line(capsys.readouterr().err)
    assert "trials.csv" in err and "objective changed" in err and "'truth.precision'" in err and "--fresh" in err
    assert (out / "trials.csv").read_bytes() == before
    # the same objective resumes such a folder as before
    assert _sweep(_spec(tmp_path, GRID, "same.toml"), out) == 0
    assert "4 done, 0 to run" in capsys.readouterr().out
    # --fresh starts over
    assert _sweep(spec, out, "--fresh") == 0
    assert "0 done, 4 to run" in capsys.readouterr().out
    assert all(r["objective"] == r["truth.precision"] for r in _rows(out / "trials.csv"))


def test_resume_with_other_keys_refuses_naming_fresh(finished, tmp_path, capsys):
    out = tmp_path / "keys"
    shutil.copytree(finished, out)
    spec = _spec(tmp_path, GRID.replace('"detector.gate"', '"features.side"').replace("[6.0, 16.0]",
                                                                                          '["near", "far"]'))
    assert _sweep(spec, out) == 2
    err = _one_line(capsys.readouterr().err)
    assert "trials.csv" in err and "another sweep" in err and "--fresh" in err


# --------------------------------------------------------------------------- 4: a bad point
@pytest.mark.parametrize("change, words", ids=["scene", "grid-scene", "log", "pair"], argvalues=[
    (('scene = "small"', 'scene = "nosuch"'), ["[sweep]: scene", "'nosuch'", "unknown scene"]),
    (('"detector.gate" = [6.0, 16.0]', '"detector.gate" = [6.0]\n"experiment.scene" = ["small", "nosuch"]'),
     ["[sweep.grid]: experiment.scene", "'nosuch'", "unknown scene"]),
    (('scene = "small"', 'log = "no_such.log"'), ["[sweep]: log", "no_such.log"]),
    # two values that are each valid, but not together
    (('"detector.gate" = [6.0, 16.0]', '"ladar.range_min" = [0.5, 20.0]\n"ladar.range_max" = [10.0, 60.0]'),
     ["trial ladar.range_min=20.0, ladar.range_max=10.0", "range_min must be below range_max: got range_min 20.0 and range_max 10.0"]),
])
def test_a_bad_point_fails_before_any_trial(tmp_path, capsys, change, words):
    spec = _spec(tmp_path, GRID.replace(*change))
    assert _sweep(spec, tmp_path / "out") == 2
    err = _one_line(capsys.readouterr().err)
    for w in ["spec.toml", *words]:
        assert w in err, err
    assert not (tmp_path / "out").exists()  # no trial ran, no folder made


# --------------------------------------------------------------------------- 11: a huge spec
@pytest.mark.parametrize("body, words", ids=["random", "optuna", "grid-2-keys", "grid-1-key"], argvalues=[
    ("[sweep.random]\nn = 100000000\n'detector.gate' = {low = 4.0, high = 25.0}\n", ["[sweep.random]: n",
                                                                                    "200,000,000 trials"]),
    ("[sweep.optuna]\nn_trials = 6000\n'detector.gate' = {low = 4.0, high = 25.0}\n", ["n_trials", "12,000"]),
    ("[sweep.grid]\n'detector.gate' = [" + ", ".join(f"{4 + i / 1000:.3f}" for i in range(500)) + "]\n"
     "'experiment.chance_draws' = [" + ", ".join(str(i) for i in range(2, 402)) + "]\n",
     ["[sweep.grid]", "400,000 trials"]),
    ("[sweep.grid]\n'detector.gate' = [" + ", ".join(f"{4 + i / 10000:.4f}" for i in range(200_000)) + "]\n",
     ["[sweep.grid]", "400,000 trials"]),
])
def test_a_sweep_above_the_limit_is_refused_at_once(tmp_path, body, words):
    """(a 200,000-point grid held 608 MB and printed nothing for many seconds)"""
    text = GRID[:GRID.index("[sweep.grid]")] + body
    t0 = time.perf_counter()
    with pytest.raises(SweepError) as exc:
        load_spec(_spec(tmp_path, text))
    assert time.perf_counter() - t0 < 5.0  # not after checking 200,000 values (30 s)
    msg = str(exc.value)
    assert "\n" not in msg and "spec.toml" in msg and f"at most {MAX_TRIALS:,}" in msg
    for w in words:
        assert w in msg, msg


def test_a_sweep_at_the_limit_is_accepted(tmp_path):
    text = GRID.replace("seeds = [0, 1]", "seeds = [0]")
    spec = load_spec(_spec(tmp_path, text[:text.index("[sweep.grid]")] + f"[sweep.random]\nn = {MAX_TRIALS}\n"
                                           "'detector.gate' = {low = 4.0, high = 25.0}\n"))
    assert spec.n_trials == MAX_TRIALS


# --------------------------------------------------------------------------- 14: two sweeps into one folder
_HOLD = """
import sys, time
from pathlib import Path
from gradedge.experiments.tools.sweep.folder import lock_folder
with lock_folder(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(120)
"""


def test_a_second_sweep_into_a_locked_folder_refuses_and_a_dead_holders_lock_is_taken_over(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        spec = _spec(tmp_path, GRID.replace("seeds = [0, 1]", "seeds = [0]"))
        assert _sweep(spec, out) == 2
        err = _one_line(capsys.readouterr().err)
        assert str(out) in err and f"pid {holder.pid} on " in err and "another --out" in err
        assert not (out / "trials.csv").exists()
    finally:
        holder.kill()  # SIGKILL: no clean-up of its own
        holder.wait(timeout=10)
    assert f"pid {holder.pid}" in (out / ".sweep.lock").read_text()  # the dead holder's lock is left behind
    assert _sweep(spec, out) == 0
    assert "0 done, 2 to run" in capsys.readouterr().out
    ids = [r["trial_id"] for r in _rows(out / "trials.csv")]
    assert len(ids) == len(set(ids)) == 2


def test_two_sweeps_into_one_folder_at_once_run_each_trial_once(tmp_path):
    spec = _spec(tmp_path, GRID)
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "gradedge.experiments.cli", "sweep", str(spec), "--workers", "0", "--out", str(out),
            "--quiet", "--no-figures"]
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
    codes = sorted(r[0] for r in results)
    ids = [r["trial_id"] for r in _rows(out / "trials.csv")]
    assert len(ids) == len(set(ids)) == 4
    if codes == [0, 2]:  # the second started while the first ran
        err = next(r[2] for r in results if r[0] == 2)
        assert err.count("\n") == 1 and "another sweep is writing into this folder" in err
    else:  # the second started after the first had finished: it found everything done
        assert codes == [0, 0] and any("4 done, 0 to run" in r[1] for r in results)


# --------------------------------------------------------------------------- 15: no port unless asked
def _listening(pids):
    import psutil

    ports = []
    for pid in pids:
        proc = psutil.Process(pid)
        for c in getattr(proc, "net_connections", getattr(proc, "connections", None))(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                ports.append((c.laddr.ip, c.laddr.port))
    return ports


def test_a_local_cluster_opens_no_http_port():
    pytest.importorskip("distributed")
    import psutil

    from gradedge.experiments.tools.sweep.runner import open_client

    me = psutil.Process()
    before = set(_listening([me.pid, *(p.pid for p in me.children(recursive=True))]))
    with open_client(2) as client:
        client.wait_for_workers(2, timeout=60)
        info = client.scheduler_info()
        assert info["services"] == {}  # no dashboard, no metrics or health routes
        workers = client.run(lambda dask_worker: sorted(dask_worker.services))
        assert workers and all(v == [] for v in workers.values())
        pids = [me.pid, *(p.pid for p in me.children(recursive=True))]
        ports = [p for p in _listening(pids) if p not in before]
    # the scheduler's comm port, and each worker's and its nanny's: nothing else
    assert len(ports) == 1 + 2 * 2, ports
    assert all(ip == "127.0.0.1" for ip, _ in ports) and 8787 not in {p for _, p in ports}


def test_a_dashboard_is_opened_when_asked(capsys):
    pytest.importorskip("distributed")
    from gradedge.experiments.tools.sweep.runner import open_client

    with open_client(1, dashboard="127.0.0.1:0") as client:
        assert set(client.scheduler_info()["services"]) == {"dashboard"}
    assert cli.main(["sweep", "x.toml", "--scheduler", "tcp://127.0.0.1:1", "--dashboard", "127.0.0.1:0"]) == 2
    assert "--dashboard is for the local cluster" in _one_line(capsys.readouterr().err)


# --------------------------------------------------------------------------- 20: unreadable and unwritable files
def test_a_binary_trials_csv_is_one_line_naming_it(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "trials.csv").write_bytes(b"trial_id,\x9e\xff\x00garbage\n" * 20)
    assert _sweep(_spec(tmp_path, GRID), out) == 2
    err = _one_line(capsys.readouterr().err)
    assert str(out / "trials.csv") in err and "not a UTF-8 text file" in err and "--fresh" in err


def test_a_full_disk_is_one_line_naming_the_file(tmp_path):
    import resource

    spec = _spec(tmp_path, GRID)
    out = tmp_path / "out"
    limit = 1500  # bytes: trials.csv's header fits, the trials' metrics do not

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.run([sys.executable, "-m", "gradedge.experiments.cli", "sweep", str(spec), "--workers", "0",
                           "--out", str(out), "--quiet"], capture_output=True, text=True, preexec_fn=small_files,
                          timeout=300)
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr
    assert err.count("\n") == 1 and "File too large" in err and "[Errno 27]" in err, err
    assert f"{out}{os.sep}" in err  # names the file


# --------------------------------------------------------------------------- Dask's TLS settings
@pytest.fixture(scope="module")
def certificate(tmp_path_factory):
    """A self-signed certificate and its key for every role (openssl's command line)."""
    if shutil.which("openssl") is None:
        pytest.skip("no openssl command")
    tmp = tmp_path_factory.mktemp("tls")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(tmp / "key.pem"),
                    "-out", str(tmp / "cert.pem"), "-days", "2", "-subj", "/CN=gradedge-test"],
                   check=True, capture_output=True)
    return tmp


def _security_file(folder, **extra):
    body = {"tls_ca_file": "cert.pem", **{f"tls_{r}_{k}": f"{k}.pem" for r in ("client", "scheduler", "worker")
                                          for k in ("cert", "key")}}
    body.update(extra)
    lines = [f"{k} = {v!r}".replace("'", '"') if isinstance(v, str) else f"{k} = {str(v).lower()}"
             for k, v in body.items()]
    path = folder / "security.toml"
    path.write_text("[security]\n" + "\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_a_local_cluster_with_tls_settings_talks_tls(certificate):
    pytest.importorskip("distributed")
    from gradedge.experiments.tools.sweep.cluster import load_security
    from gradedge.experiments.tools.sweep.runner import open_client

    security = load_security(_security_file(certificate, tls_min_version="1.2"))
    assert security.require_encryption and security.tls_ca_file == str(certificate / "cert.pem")
    with open_client(1, security=security) as client:
        assert client.scheduler.address.startswith("tls://127.0.0.1:")
        assert client.submit(sum, [1, 2], pure=False).result(timeout=60) == 3


@pytest.mark.parametrize("extra, words", [
    ({"tls_certificate": "cert.pem"}, ["[security]: tls_certificate", "unknown key"]),
    ({"tls_ca_file": "missing.pem"}, ["[security]: tls_ca_file", "no such file"]),
    ({"require_encryption": "yes"}, ["require_encryption", "true or false"]),
    ({"tls_min_version": "1.0"}, ["tls_min_version", '"1.2" or "1.3"']),
])
def test_a_bad_security_file_is_one_line_naming_the_key(certificate, tmp_path, capsys, extra, words):
    pytest.importorskip("distributed")
    for name in ("cert.pem", "key.pem"):
        shutil.copy(certificate / name, tmp_path / name)
    sec = _security_file(tmp_path, **extra)
    assert _sweep(_spec(tmp_path, GRID), tmp_path / "out", "--security", str(sec)) == 2
    err = _one_line(capsys.readouterr().err)
    for w in ["security.toml", *words]:
        assert w in err, err
    assert not (tmp_path / "out").exists()


#: Enough trials that a stop 1.5 s in comes while they run (the cluster takes ~1 s to start).
GATES = (4, 6, 9, 12, 16, 20, 25, 30, 36, 42, 49, 56, 64, 72, 81, 90)


def _gradedge_sweep(out, *extra):
    exe = Path(sys.executable).with_name("gradedge")
    return subprocess.Popen([str(exe), "sweep", "--scene", "small", "--grid", f"detector.gate={','.join(map(str, GATES))}",
                             "--set", "protocol.repeats=2", "--out", str(out), "--quiet", "--no-figures", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


@pytest.mark.parametrize("sig,delay", [("SIGINT", 0.4), ("SIGINT", 1.5), ("SIGTERM", 0.4)],
                         ids=["ctrl-c-as-the-cluster-starts", "ctrl-c-while-it-runs", "sigterm-as-it-starts"])
def test_a_sweep_on_workers_stops_with_one_line_and_resumes(tmp_path, sig, delay):
    # Ctrl-C at a terminal reaches the whole process group (here: killpg), the Dask worker
    # processes included; whenever it comes — while the cluster starts, or while trials
    # run — the console gets one line, no worker traceback, and the folder resumes to the
    # full sweep.  SIGTERM goes to the sweep's own process, as `kill` sends it.
    pytest.importorskip("distributed")
    import signal as _signal

    out = tmp_path / "sw"
    proc = _gradedge_sweep(out, "--workers", "2")
    time.sleep(delay)
    if sig == "SIGINT":
        os.killpg(proc.pid, _signal.SIGINT)
    else:
        proc.send_signal(_signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    lines = [line for line in err.splitlines() if line.strip()]
    if proc.returncode == 0:  # the whole sweep finished first (a fast machine): nothing to stop
        assert lines == []
    else:
        assert proc.returncode == (130 if sig == "SIGINT" else 143), err  # what it said instead, if not
        assert lines == ["gradedge: interrupted" if sig == "SIGINT" else "gradedge: terminated (SIGTERM)"], err
    if delay < 1.0:
        return  # stopped before any trial: nothing to resume from (the next case resumes)
    again = _gradedge_sweep(out, "--workers", "0")  # in this process: the same trials, no cluster to start
    _, err = again.communicate(timeout=120)
    assert again.returncode == 0 and err.strip() == "", err
    rows = _rows(out / "trials.csv")
    assert sorted(float(r["detector.gate"]) for r in rows) == [float(g) for g in GATES]


class _FailingCluster:
    """A cluster whose start fails as a nanny whose worker took a Ctrl-C does, with the
    interrupt to this process ``signal_after`` s later (None: none comes)."""

    def __init__(self, signal_after):
        self.signal_after = signal_after

    def __call__(self, *args, **kwargs):
        import signal
        import threading

        if self.signal_after is not None:
            main = threading.main_thread().ident
            threading.Timer(self.signal_after, lambda: signal.pthread_kill(main, signal.SIGINT)).start()
        raise RuntimeError("_Nanny failed to start.")


def test_a_start_that_fails_before_its_own_interrupt_arrives_is_the_interrupt(monkeypatch):
    # a worker takes the Ctrl-C first and fails the start; the same Ctrl-C reaches this
    # process's handler a moment later: the interrupt is what happened (once: code 3, "bug")
    from gradedge.experiments.tools.sweep import cluster

    monkeypatch.setattr(cluster, "local_cluster", _FailingCluster(signal_after=0.1))
    assert cluster.INTERRUPT_GRACE_S >= 0.3
    with pytest.raises(KeyboardInterrupt):
        with cluster.open_client(2):
            pytest.fail("no client: the start failed")


def test_a_cluster_that_cannot_start_is_one_line_naming_it(monkeypatch, tmp_path, capsys):
    from gradedge.experiments.tools.sweep import cluster

    monkeypatch.setattr(cluster, "local_cluster", _FailingCluster(signal_after=None))
    with pytest.raises(cluster.ClusterStartError, match=r"the local Dask cluster did not start: RuntimeError: "
                                                        r"_Nanny failed to start\."):
        with cluster.open_client(2):
            pass
    # a bug while the cluster starts stays a bug (its own exception), not a "did not start"
    def broken(*a, **k):
        raise TypeError("a bug")

    monkeypatch.setattr(cluster, "local_cluster", broken)
    with pytest.raises(TypeError, match="a bug"):
        with cluster.open_client(2):
            pass
    monkeypatch.setattr(cluster, "local_cluster", _FailingCluster(signal_after=None))
    # through the program: a user's error (exit 2, one line), not "a bug, please report it"
    code = cli.main(["sweep", "--scene", "small", "--grid", "detector.gate=4,9", "--workers", "2", "--quiet",
                     "--no-figures", "--out", str(tmp_path / "sw")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "gradedge: error: the local Dask cluster did not start" in err, err


def test_a_refused_sweep_starts_no_cluster_and_leaves_no_folder(tmp_path, capsys, monkeypatch):
    # the cluster (and its workers.log) starts only once the folder is locked and checked
    from gradedge.experiments.tools.sweep import cluster

    started = []
    monkeypatch.setattr(cluster, "local_cluster", lambda *a, **k: started.append(1) or (_ for _ in ()).throw(
        AssertionError("a cluster was started")))
    out = tmp_path / "never"
    code = cli.main(["sweep", "--scene", "nosuch", "--grid", "detector.gate=4,9", "--workers", "2", "--out", str(out)])
    assert code == 2 and "nosuch" in capsys.readouterr().err
    assert not out.exists() and started == []


def test_an_objective_that_is_no_metric_stops_at_the_first_trial_and_leaves_no_new_folder(tmp_path, capsys):
    # known only from a trial's metrics.json: the folder the sweep made (trials.csv with its
    # header, sweep.json, the lock) once stayed behind
    spec = tmp_path / "badbest.toml"
    spec.write_text('[sweep]\nscene = "small"\nbest = "nosuch.metric"\nset = ["protocol.repeats=2"]\n'
                    '[sweep.grid]\n"detector.gate" = [9.0, 16.0]\n', encoding="utf-8")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--workers", "0", "--quiet", "--no-figures", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "objective 'nosuch.metric' is not a metric of metrics.json" in err, err
    assert not out.exists()
    kept = tmp_path / "kept"  # a folder that was there before is the user's: it stays
    kept.mkdir()
    (kept / "notes.txt").write_text("mine", encoding="utf-8")
    assert cli.main(["sweep", str(spec), "--workers", "0", "--quiet", "--no-figures", "--out", str(kept)]) == 2
    assert (kept / "notes.txt").read_text(encoding="utf-8") == "mine"


def test_a_sweep_that_has_recorded_trials_keeps_them_when_a_later_one_lacks_the_objective(tmp_path, capsys):
    # the folder made for the sweep went, with the trial it had recorded
    spec = tmp_path / "late.toml"
    spec.write_text('[sweep]\nscene = "small"\nbest = "repeatability.headline.kappa"\nset = ["protocol.repeats=2"]\n'
                    '[sweep.grid]\n"protocol.eps_m" = [[0.2], [0.1]]\n', encoding="utf-8")  # 0.1: no headline cell
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--workers", "0", "--quiet", "--no-figures", "--out", str(out)]) == 2
    assert "objective 'repeatability.headline.kappa' is not a metric" in capsys.readouterr().err
    assert len(_rows(out / "trials.csv")) == 1


def test_resume_with_an_objective_some_stored_trials_lack_refuses(tmp_path, capsys):
    # it had blanked those trials' objective and picked the best among the others, where a
    # fresh sweep stops at the first trial that lacks it
    body = ('[sweep]\nscene = "small"\nbest = "{best}"\nset = ["protocol.repeats=2"]\n'
            '[sweep.grid]\n"protocol.eps_m" = [[0.2], [0.1]]\n')  # 0.1: no headline cell
    first = tmp_path / "first.toml"
    first.write_text(body.format(best="gain_all"), encoding="utf-8")
    out = tmp_path / "out"
    assert _sweep(first, out) == 0
    capsys.readouterr()
    before = (out / "trials.csv").read_bytes()
    second = tmp_path / "second.toml"
    second.write_text(body.format(best="repeatability.headline.kappa"), encoding="utf-8")
    assert _sweep(second, out) == 2
    err = _one_line(capsys.readouterr().err)
    assert "'repeatability.headline.kappa' is not a metric of 1 of the 2 stored trials' metrics" in err, err
    assert (out / "trials.csv").read_bytes() == before
