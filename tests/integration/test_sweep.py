"""gradedge sweep: spec validation, trial expansion, in-process and Dask runs, resume."""

import csv
import hashlib

import pytest

from gradedge.experiments import cli
from gradedge.experiments.config import dump_toml, load_config
from gradedge.experiments.pipeline.run import PROTOCOL_VERSION
from gradedge.experiments.tools.sweep.points import expand_trials, source_digest
from gradedge.experiments.tools.sweep.runner import run_sweep
from gradedge.experiments.tools.sweep.spec import SweepError, load_spec
from tests.helpers import dask_processes

GRID = """
[sweep]
scene = "small"
seeds = [0, 1]
set = ["experiment.chance_draws=4"]
[sweep.grid]
"detector.gate" = [6.0, 16.0]
"""


def write_spec(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def read_rows(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _metrics_only(rows):
    """trial_id -> the row without its timing."""
    return {r["trial_id"]: {k: v for k, v in r.items() if k != "seconds"} for r in rows}


# --------------------------------------------------------------------------- spec validation
@pytest.mark.parametrize("text, words", [
    ("[sweeps]\nseeds = [0]\n", ["sweeps", "unknown table"]),
    ("[sweep]\nscene = 'small'\nseed = 1\n[sweep.grid]\n'detector.gate' = [6.0]\n", ["[sweep]", "seed", "unknown key"]),
    ("[sweep]\nscene = 'small'\n[sweep.grid]\n", ["empty grid"]),
    ("[sweep]\nscene = 'small'\n", ["exactly one of"]),
    ("[sweep]\nscene = 'small'\n[sweep.grid]\ngate = [6.0]\n", ["gate", "dotted config key"]),
    ("[sweep]\nscene = 'small'\n[sweep.grid]\n'detector.gatee' = [6.0]\n", ["detector.gatee", "gatee", "unknown key"]),
    ("[sweep]\nscene = 'small'\n[sweep.grid]\n'detector.gate' = [-1.0]\n", ["detector.gate", "gate", "> 0"]),
    ("[sweep]\nscene = 'small'\n[sweep.grid]\n'detector.gate' = []\n", ["detector.gate", "empty"]),
    ("[sweep]\nscene = 'small'\n[sweep.grid]\n'experiment.seed' = [1, 2]\n", ["experiment.seed", "seeds"]),
    ("[sweep]\nscene = 'small'\nlog = 'x.log'\n[sweep.grid]\n'detector.gate' = [6.0]\n", ["exclude"]),
    ("[sweep]\nscene = 'small'\n[sweep.random]\nn = 3\n'detector.gate' = {low = 9.0, high = 4.0}\n",
     ["detector.gate", "low < high"]),
    ("[sweep]\nscene = 'small'\n[sweep.random]\nnn = 3\n'detector.gate' = {low = 4.0, high = 9.0}\n", ["nn"]),
    ("[sweep]\nscene = 'small'\n[sweep.optuna]\ndirection = 'up'\n'detector.gate' = {low = 4.0, high = 9.0}\n",
     ["direction"]),
    # one key both quoted and as a nested table: half of the grid would have been lost
    ("[sweep]\nscene = 'small'\n[sweep.grid]\n'detector.gate' = [3.0, 9.0]\n[sweep.grid.detector]\ngate = [16.0]\n",
     ["detector.gate", "swept twice"]),
    ("[sweep]\nscene = 'small'\ndirection = 'minimize'\n[sweep.optuna]\ndirection = 'maximize'\n"
     "'detector.gate' = {low = 4.0, high = 9.0}\n", ["direction and [sweep.optuna] direction differ"]),
])
def test_bad_specs_name_the_table_and_key(tmp_path, text, words):
    with pytest.raises(SweepError) as exc:
        load_spec(write_spec(tmp_path, text))
    for w in words:
        assert w in str(exc.value), str(exc.value)
    assert "spec.toml" in str(exc.value)


def test_bad_spec_is_one_line_from_the_cli(tmp_path, capsys):
    path = write_spec(tmp_path, "[sweep]\nscene = 'small'\n[sweep.grid]\n'detector.gatee' = [6.0]\n")
    assert cli.main(["sweep", str(path), "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "detector.gatee" in err
    assert not (tmp_path / "o").exists()  # failed before any work


# --------------------------------------------------------------------------- expansion
def test_a_trials_id_changes_with_its_scene_files_content(tmp_path):
    # a folder resumed after the scene file changed ran none of its trials again and kept
    # the old numbers: the id holds the file's digest (and the protocol's version)
    import gradedge.scenes as scenes

    scene = tmp_path / "mine.toml"
    scene.write_bytes(scenes.scene_path("small").read_bytes())
    text = GRID.replace('scene = "small"', f'scene = "{scene}"')
    before = [t.trial_id for t in expand_trials(load_spec(write_spec(tmp_path, text)))]
    assert before == [t.trial_id for t in expand_trials(load_spec(write_spec(tmp_path, text, "b.toml")))]
    scene.write_bytes(scene.read_bytes() + b"\n# edited\n")
    after = [t.trial_id for t in expand_trials(load_spec(write_spec(tmp_path, text, "c.toml")))]
    assert not set(before) & set(after)
    t = expand_trials(load_spec(write_spec(tmp_path, text, "d.toml")))[0]
    assert source_digest(t.config, False).endswith(f"protocol {PROTOCOL_VERSION}")


def test_grid_expansion_and_ids_are_stable(tmp_path):
    spec = load_spec(write_spec(tmp_path, GRID))
    trials = expand_trials(spec)
    assert [(dict(t.point)["detector.gate"], t.seed) for t in trials] == [(6.0, 0), (6.0, 1), (16.0, 0), (16.0, 1)]
    assert [t.trial_id for t in trials] == [t.trial_id for t in expand_trials(load_spec(write_spec(tmp_path, GRID, "b.toml")))]
    assert len({t.trial_id for t in trials}) == 4
    for t in trials:
        assert t.trial_id == hashlib.sha1((dump_toml(t.config) + "\n" + source_digest(t.config, False)).encode()
                                          ).hexdigest()[:12]
        assert t.config["experiment"]["seed"] == t.seed and t.config["experiment"]["chance_draws"] == 4
        assert t.config["detector"]["gate"] == dict(t.point)["detector.gate"]
    # the simulation is shared by the trials of one seed
    assert len({t.group for t in trials}) == 2
    # nested-table keys are the same keys as quoted dotted ones
    nested = GRID.replace('"detector.gate" = [6.0, 16.0]', "detector.gate = [6.0, 16.0]")
    assert [t.trial_id for t in expand_trials(load_spec(write_spec(tmp_path, nested, "c.toml")))] == \
        [t.trial_id for t in trials]


RANDOM = """
[sweep]
scene = "small"
set = ["experiment.chance_draws=4"]
[sweep.random]
n = 6
seed = {seed}
"detector.gate" = {{low = 4.0, high = 25.0, log = true}}
"experiment.chance_draws" = {{low = 3, high = 6}}
"features.side" = ["near", "far"]
"""


def test_random_search_is_reproducible_for_a_seed(tmp_path):
    a = expand_trials(load_spec(write_spec(tmp_path, RANDOM.format(seed=7), "a.toml")))
    b = expand_trials(load_spec(write_spec(tmp_path, RANDOM.format(seed=7), "b.toml")))
    c = expand_trials(load_spec(write_spec(tmp_path, RANDOM.format(seed=8), "c.toml")))
    assert [t.trial_id for t in a] == [t.trial_id for t in b]
    assert [t.trial_id for t in a] != [t.trial_id for t in c]
    for t in a:
        p = dict(t.point)
        assert 4.0 <= p["detector.gate"] <= 25.0 and isinstance(p["detector.gate"], float)
        assert p["experiment.chance_draws"] in range(3, 7) and isinstance(p["experiment.chance_draws"], int)
        assert p["features.side"] in ("near", "far") and t.config["features"]["side"] == p["features.side"]


# --------------------------------------------------------------------------- in-process runs
@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("grid")
    spec_path = write_spec(tmp, GRID)
    out = tmp / "out"
    assert cli.main(["sweep", str(spec_path), "--workers", "0", "--out", str(out), "--quiet"]) == 0
    return spec_path, out


def test_in_process_sweep_writes_trials_summary_plots_and_best(grid_run):
    spec_path, out = grid_run
    rows = read_rows(out / "trials.csv")
    assert len(rows) == 4 and all(r["status"] == "ok" and r["error"] == "" for r in rows)
    assert list(rows[0]) == ["trial_id", "detector.gate", "seed", "repeatability.headline.kappa",
                             "repeatability.headline.rate", "repeatability.headline.chance", "truth.own.precision",
                             "truth.own.recall", "gain_all", "ratio_gain_all", "repeated_all", "null_repeated_all",
                             "truth.precision", "truth.recall", "objective", "status", "error", "seconds"]
    assert {(r["detector.gate"], r["seed"]) for r in rows} == {("6.0", "0"), ("6.0", "1"), ("16.0", "0"), ("16.0", "1")}
    summary = read_rows(out / "summary.csv")
    assert [s["detector.gate"] for s in summary] == ["6.0", "16.0"]
    for s in summary:
        assert s["n_seeds"] == "2" and s["n_ok"] == "2" and s["gain_all_count"] == "2"
        mine = [float(r["gain_all"]) for r in rows if r["detector.gate"] == s["detector.gate"]]
        assert float(s["gain_all_mean"]) == pytest.approx(sum(mine) / 2)
    for metric in ("gain_all", "ratio_gain_all", "truth.precision", "truth.recall"):
        assert (out / f"{metric}.png").stat().st_size > 0
    assert (out / "spec.toml").read_text() == spec_path.read_text()
    assert "timings_s" in (out / "run.json").read_text()
    best = load_config(out / "best.toml")
    assert best.scene == "small" and best.chance_draws == 4 and best.seed == 0
    means = {s["detector.gate"]: float(s["objective_mean"]) for s in summary}
    assert best.detector.gate == float(max(means, key=means.get))


def test_best_toml_runs_with_repeatability(grid_run, tmp_path, capsys):
    _, out = grid_run
    argv = ["repeatability", "--config", str(out / "best.toml"), "--quiet", "--no-figures", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    assert "scene small" in capsys.readouterr().out


def test_rerun_resumes_from_trials_csv(grid_run, tmp_path, capsys):
    spec_path, first = grid_run
    out = tmp_path / "out"
    out.mkdir()
    (out / "trials.csv").write_bytes((first / "trials.csv").read_bytes())
    argv = ["sweep", str(spec_path), "--workers", "0", "--out", str(out), "--quiet", "--no-figures"]
    assert cli.main(argv) == 0
    assert "4 done, 0 to run" in capsys.readouterr().out
    assert (out / "trials.csv").read_bytes() == (first / "trials.csv").read_bytes()  # nothing recomputed
    lines = (out / "trials.csv").read_text().splitlines()
    (out / "trials.csv").write_text("\n".join(lines[:2] + lines[3:]) + "\n")
    assert cli.main(argv) == 0
    assert "3 done, 1 to run" in capsys.readouterr().out
    assert _metrics_only(read_rows(out / "trials.csv")) == _metrics_only(read_rows(first / "trials.csv"))


def test_no_figures_draws_no_plot_and_removes_an_earlier_sweeps(grid_run, tmp_path, capsys):
    import shutil

    from gradedge.experiments.tools.sweep.spec import HEADLINE_METRICS

    spec_path, first = grid_run
    out = tmp_path / "out"
    shutil.copytree(first, out)
    assert all((out / f"{m}.png").exists() for m in HEADLINE_METRICS)
    argv = ["sweep", str(spec_path), "--workers", "0", "--out", str(out), "--quiet", "--no-figures"]
    assert cli.main(argv) == 0 and "4 done, 0 to run" in capsys.readouterr().out
    assert not list(out.glob("*.png"))  # the earlier plots would not show this summary
    assert (out / "summary.csv").read_bytes() == (first / "summary.csv").read_bytes()


def test_failing_trials_are_recorded_and_the_others_complete(tmp_path, monkeypatch):
    import gradedge.experiments.tools.sweep.runner as sweep

    # a group whose simulation fails fails both its trials (an unknown scene is refused
    # before any work: test_a_bad_point_fails_before_any_trial)
    text = GRID.replace('"detector.gate" = [6.0, 16.0]', '"detector.gate" = [6.0, 16.0]\n'
                        '"experiment.scene" = ["small", "wall"]')
    text = text.replace("seeds = [0, 1]", "seeds = [0]")
    real, real_sim = sweep.evaluate_trial, sweep.simulate_group

    def flaky(config, log=False, shared=None):  # and one trial's evaluation raises
        if config["detector"]["gate"] == 6.0 and config["experiment"]["scene"] == "small":
            raise RuntimeError("injected\nfailure")
        return real(config, log, shared)

    def flaky_sim(config):
        if config["experiment"]["scene"] == "wall":
            raise RuntimeError("cannot simulate wall")
        return real_sim(config)

    monkeypatch.setattr(sweep, "evaluate_trial", flaky)
    monkeypatch.setattr(sweep, "simulate_group", flaky_sim)
    result = run_sweep(load_spec(write_spec(tmp_path, text)), tmp_path / "out", figures=False)
    rows = {(r["detector.gate"], r["experiment.scene"]): r for r in read_rows(tmp_path / "out" / "trials.csv")}
    assert len(rows) == 4 and result.n_errors == 3
    assert rows[("16.0", "small")]["status"] == "ok"
    assert rows[("6.0", "small")]["error"] == "RuntimeError: injected failure"
    for gate in ("6.0", "16.0"):
        assert rows[(gate, "wall")]["status"] == "error"
        assert rows[(gate, "wall")]["error"] == "RuntimeError: cannot simulate wall"
    assert load_config(tmp_path / "out" / "best.toml").detector.gate == 16.0


OPTUNA = """
[sweep]
scene = "small"
seeds = [0]
set = ["experiment.chance_draws=4"]
[sweep.optuna]
n_trials = 3
batch = 2
seed = 5
objective = "truth.precision"
"detector.gate" = {low = 4.0, high = 25.0}
"""


def test_optuna_in_process_is_reproducible_and_resumes(tmp_path):
    spec = load_spec(write_spec(tmp_path, OPTUNA))
    a = run_sweep(spec, tmp_path / "a", figures=False)
    b = run_sweep(spec, tmp_path / "b", figures=False)
    assert len(a.trials) == 3 and a.n_run == 3 and a.n_errors == 0
    assert [t.trial_id for t in a.trials] == [t.trial_id for t in b.trials]
    rows = read_rows(tmp_path / "a" / "trials.csv")
    assert all(r["objective"] == r["truth.precision"] for r in rows)
    again = run_sweep(spec, tmp_path / "a", figures=False)
    assert again.n_done == 3 and again.n_run == 0
    assert [t.trial_id for t in again.trials] == [t.trial_id for t in a.trials]
    assert load_config(tmp_path / "a" / "best.toml").detector.gate == dict(a.best["point"])["detector.gate"]


# --------------------------------------------------------------------------- Dask
def test_sweep_on_a_dask_cluster_in_other_processes_matches_in_process(grid_run, tmp_path, capsys):
    pytest.importorskip("distributed")
    spec_path, first = grid_run
    with dask_processes(tmp_path) as address:
        assert address.startswith("tcp://127.0.0.1:")
        out = tmp_path / "dask"
        assert cli.main(["sweep", str(spec_path), "--scheduler", address, "--out", str(out), "--quiet",
                         "--no-figures"]) == 0
        assert "0 done, 4 to run" in capsys.readouterr().out
    # deterministic: the same trial ids give the same metrics whatever ran them
    assert _metrics_only(read_rows(out / "trials.csv")) == _metrics_only(read_rows(first / "trials.csv"))
    assert (out / "summary.csv").read_text() == (first / "summary.csv").read_text()
    assert (out / "best.toml").read_text() == (first / "best.toml").read_text()


def test_a_one_line_grid_from_the_command_line_is_the_same_sweep_as_its_spec_file(tmp_path, capsys):
    # the paper count's chance draws: a key the protocol's kappa does not depend on, so a tie
    argv = ["sweep", "--scene", "small", "--grid", "experiment.chance_draws=4,5", "--workers", "0", "--quiet",
            "--no-figures"]
    assert cli.main(argv + ["--out", str(tmp_path / "line")]) == 0
    out = capsys.readouterr().out
    spec_copy = tmp_path / "line" / "spec.toml"
    assert cli.main(["sweep", str(spec_copy), "--workers", "0", "--quiet", "--no-figures", "--out", str(tmp_path / "file")]) == 0
    capsys.readouterr()
    line, file = read_rows(tmp_path / "line" / "trials.csv"), read_rows(tmp_path / "file" / "trials.csv")
    assert _metrics_only(line) == _metrics_only(file) and len(line) == 2
    # a tie is said, not picked silently
    assert "tied with 1 other point(s)" in out and "experiment.chance_draws=5" in out.split("tied with", 1)[1]
    for bad, words in ((["--grid", "detector.gate"], "expected KEY=V1,V2"),
                       ([str(spec_copy), "--grid", "detector.gate=9"], "exclude each other"),
                       ([], "give a sweep spec file, or a grid"),
                       # a second --grid of one key once replaced the first's values without a word
                       (["--scene", "small", "--grid", "detector.gate=9", "--grid", "detector.gate=16"],
                        "--grid detector.gate is given twice"),
                       # an empty item was dropped without a word
                       (["--scene", "small", "--grid", "detector.gate=9,,16"], "an empty value"),
                       (["--scene", "small", "--grid", "detector.gate=9", "--seeds", "0,,1"], "expected whole numbers")):
        assert cli.main(["sweep", *bad, "--workers", "0", "--out", str(tmp_path / "bad")]) == 2
        assert words in capsys.readouterr().err


def test_detect_help_offers_no_config_it_lacks(capsys):
    with pytest.raises(SystemExit):
        cli.main(["detect", "--help"])
    text = capsys.readouterr().out
    assert "--config" not in text and "--set" in text


def test_trials_that_differ_in_the_protocols_windows_are_simulated_apart(tmp_path, capsys):
    # protocol.repeats (and enabled, poses_per_window) decide a scene's windows: trials that differ
    # only there shared the first one's simulation, and so its windows and numbers
    import json

    out = tmp_path / "sw"
    assert cli.main(["sweep", "--scene", "small", "--grid", "protocol.repeats=3,2", "--workers", "0", "--quiet",
                     "--no-figures", "--out", str(out)]) == 0
    got = {}
    for line in (out / "metrics.jsonl").read_text(encoding="utf-8").splitlines():
        rep = json.loads(line)["metrics"]["repeatability"]
        got[rep["windows"]] = rep["headline"]["kappa"]
    assert sorted(got) == [2, 3]
    for repeats in (2, 3):
        run = tmp_path / f"r{repeats}"
        assert cli.main(["repeatability", "--scene", "small", "--set", f"protocol.repeats={repeats}", "--quiet",
                         "--no-figures", "--out", str(run)]) == 0
        direct = json.loads((run / "latest" / "metrics.json").read_text(encoding="utf-8"))["repeatability"]
        assert got[repeats] == direct["headline"]["kappa"]
    capsys.readouterr()


def test_the_best_point_is_one_with_its_objective_at_every_seed(tmp_path):
    # a point whose objective only one of its four seeds had (the others found nothing)
    # beat the points measured at all four; Optuna already failed such a point
    from gradedge.experiments.tools.sweep.summary import best_point

    spec = load_spec(write_spec(tmp_path, GRID))

    def entry(gate, mean, count):
        return {"point": (("detector.gate", gate),), "n_seeds": 4,
                "metrics": {"objective": {"mean": mean, "std": None, "count": count}}}

    summary = [entry(6.0, 0.9, 1), entry(16.0, 0.2, 4), entry(25.0, 0.1, 4)]
    assert best_point(spec, summary)["point"] == (("detector.gate", 16.0),)
    assert best_point(spec, [entry(6.0, 0.9, 3)]) is None
