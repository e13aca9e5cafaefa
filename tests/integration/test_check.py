"""gradedge check: golden metrics with tolerances; the shipped scenes' goldens hold."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gradedge.experiments import cli
from gradedge.experiments.tools.check import check, format_table, update_golden
from gradedge.experiments.config import ConfigError, ExperimentConfig

GOLDEN = Path(__file__).resolve().parents[2] / "experiments" / "golden"


def _run(capsys, argv):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.default_protocol  # the default run, as a user runs it
@pytest.mark.parametrize("golden", sorted(GOLDEN.glob("*.toml")), ids=lambda p: p.stem)
def test_every_golden_is_current_and_holds(golden, request):
    """Each golden's experiment, run now, gives the golden's values (to 1e-9: a change that
    moves a number must bless it, so a golden is never stale) and so holds; bless an
    intended change with ``gradedge check --golden FILE --update``."""
    import math

    from gradedge.experiments.pipeline.experiment import run_experiment
    from gradedge.experiments.results import json_ready
    from gradedge.experiments.config import read_toml
    from gradedge.experiments.tools.check import golden_run_config

    log = str(request.getfixturevalue("fr079")) if golden.stem == "fr079" else None  # skips without the log
    config = golden_run_config(golden, log=log)
    metrics = json.loads(json.dumps(json_ready(run_experiment(config).metrics())))
    rows = check(metrics, golden)
    assert rows and all(r.holds for r in rows), "\n" + format_table(rows)
    stale = [r.metric for r in rows if not math.isclose(r.now, r.golden, rel_tol=1e-9, abs_tol=1e-12)]
    assert not stale, f"{golden.name} is stale in {stale}: bless it again\n" + format_table(rows)
    assert read_toml(golden)["golden"]["protocol_version"] == metrics["repeatability"]["protocol_version"]


def test_goldens_exist_for_every_scene_with_poses_the_3d_default_and_the_shared_log():
    import gradedge.scenes as scenes

    with_poses = {name for name in scenes.available() if len(scenes.load(name).poses) >= 2}
    assert {p.stem for p in GOLDEN.glob("*.toml")} == with_poses | {"outdoor_3d_vlp16", "fr079"}


def test_check_refuses_a_run_of_another_experiment_in_one_line(tmp_path, capsys):
    code, _, err = _run(capsys, ["-q", "repeatability", "--scene", "small", "--no-figures", "--out", str(tmp_path)])
    assert code == 0, err
    for golden, why in (("paper_outdoor", "scene small (golden paper_outdoor)"),
                        ("outdoor_3d_vlp16", "sensor none (golden"), ("fr079", "log none (golden")):
        code, out, err = _run(capsys, ["check", str(tmp_path / "latest"), "--golden", str(GOLDEN / f"{golden}.toml")])
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
        assert "is not the experiment this golden records" in err and why in err, err
    # the same experiment, another detector: refused too, naming the detector
    code, _, err = _run(capsys, ["-q", "repeatability", "--scene", "small", "--detector", "planar", "--no-figures",
                                 "--out", str(tmp_path / "planar")])
    code, _, err = _run(capsys, ["check", str(tmp_path / "planar" / "latest"), "--golden", str(GOLDEN / "small.toml")])
    assert code == 2 and "detector.name planar (golden gradient)" in err, err


@pytest.mark.default_protocol
def test_check_with_only_a_golden_runs_its_experiment(capsys):
    code, out, err = _run(capsys, ["check", "--golden", str(GOLDEN / "small.toml"), "--quiet"])
    assert code == 0, err
    assert "repeatability.headline.kappa" in out and "all 9 metrics hold" in out


def _metrics(**over):
    m = {"gain_all": 8, "ratio_gain_all": 40.0, "null_repeated_all": 9, "truth": {"precision": 0.67},
         "by_radius": [{"gain_all": 2}, {"gain_all": 8}]}
    m.update(over)
    return m


def _golden(tmp_path, text):
    path = tmp_path / "g.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_verdicts(tmp_path):
    g = _golden(tmp_path, """
[metrics."gain_all"]
value = 8
better = "higher"
tolerance = 1
[metrics."ratio_gain_all"]
value = 40
rel_tolerance = 0.25
[metrics."null_repeated_all"]
value = 9
better = "equal"
[metrics."truth.precision"]
value = 0.70
better = "higher"
tolerance = 0.02
[metrics."by_radius.1.gain_all"]
value = 8
better = "lower"
tolerance = 0
""")
    rows = {r.metric: r for r in check(_metrics(), g)}
    assert rows["gain_all"].verdict == "ok" and rows["null_repeated_all"].verdict == "ok"
    assert rows["truth.precision"].verdict == "REGRESSION"  # 0.67 < 0.70 − 0.02
    assert rows["by_radius.1.gain_all"].verdict == "ok"
    rows = {r.metric: r for r in check(_metrics(gain_all=7, ratio_gain_all=60.0, null_repeated_all=10), g)}
    assert rows["gain_all"].verdict == "ok"  # within its tolerance of 1
    assert rows["ratio_gain_all"].verdict == "improved"  # 60 > 40 + 0.25·40
    assert rows["null_repeated_all"].verdict == "REGRESSION"  # "equal": any change
    rows = {r.metric: r for r in check(_metrics(gain_all=6, ratio_gain_all=None), g)}
    assert rows["gain_all"].verdict == "REGRESSION" and rows["ratio_gain_all"].verdict == "REGRESSION"
    assert rows["ratio_gain_all"].now is None and "missing" in format_table(list(rows.values()))


def _complete_run(tmp_path, name="run"):
    """A folder with the completion mark a finished run writes last."""
    run = tmp_path / name
    run.mkdir()
    (run / "run.json").write_text('{"complete": true}\n', encoding="utf-8")
    return run


def test_cli_exit_codes_and_update(tmp_path, capsys):
    run = _complete_run(tmp_path)
    (run / "metrics.json").write_text(json.dumps(_metrics()), encoding="utf-8")
    golden = tmp_path / "new.toml"
    code, out, _ = _run(capsys, ["check", str(run), "--golden", str(golden), "--update"])
    assert code == 0 and golden.is_file() and "blessed" in out
    code, out, _ = _run(capsys, ["check", str(run), "--golden", str(golden)])
    assert code == 0 and "all" in out and "metrics hold" in out
    # a worse run fails with exit 1 and names the metric
    (run / "metrics.json").write_text(json.dumps(_metrics(gain_all=5)), encoding="utf-8")
    code, out, _ = _run(capsys, ["check", str(run), "--golden", str(golden)])
    assert code == 1 and "REGRESSION" in out and "gain_all" in out.splitlines()[-1]
    # --update refreshes the values, keeping each metric's direction and tolerance
    text = golden.read_text().replace("tolerance = 1.0", "tolerance = 3.0", 1)
    golden.write_text(text)
    update_golden(_metrics(gain_all=5), golden)
    again = golden.read_text()
    assert 'value = 5.0' in again and "tolerance = 3.0" in again


def test_bad_golden_and_metrics_are_one_line_errors(tmp_path, capsys):
    run = _complete_run(tmp_path)
    (run / "metrics.json").write_text("{not json", encoding="utf-8")
    good = _golden(tmp_path, '[metrics."gain_all"]\nvalue = 1\n')
    code, _, err = _run(capsys, ["check", str(run), "--golden", str(good)])
    assert code == 2 and "metrics.json" in err and err.count("\n") == 1
    (run / "metrics.json").write_text(json.dumps(_metrics()), encoding="utf-8")
    for text, match in (('[metrics."gain_all"]\nvalue = "x"\n', "finite number"),
                        ('[metrics."gain_all"]\nvalue = 1\nbetter = "more"\n', "better must be"),
                        ('[metrics."gain_all"]\nvalue = 1\ntolerance = 1\nrel_tolerance = 0.1\n', "not both"),
                        ('[metrics."gain_all"]\nvalue = 1\ntol = 1\n', "unknown key"),
                        ("[golden]\n", "needs a")):
        with pytest.raises(ConfigError, match=match):
            check(_metrics(), _golden(tmp_path, text))


def test_only_a_complete_result_is_checked(tmp_path, capsys):
    """Issue 25 case 2: a folder a SIGTERM left (``.tmp-…``, run.json without the mark), one
    holding only metrics.json, or whose run.json says incomplete: one line naming the
    folder's run.json or the folder, exit 2, for the check, --update and the metrics file itself."""
    golden = _golden(tmp_path, '[metrics."gain_all"]\nvalue = 8\n')
    only = tmp_path / "only"
    only.mkdir()
    tmp = tmp_path / ".tmp-paper_outdoor_gradient-4242-0a1b2c3d"
    tmp.mkdir()
    (tmp / "run.json").write_text('{"command": ["gradedge"], "timings_s": {}}\n', encoding="utf-8")
    marked_tmp = tmp_path / ".tmp-x-1-00000000"  # marked, killed before the rename
    marked_tmp.mkdir()
    (marked_tmp / "run.json").write_text('{"complete": true}\n', encoding="utf-8")
    unmarked = tmp_path / "unmarked"
    unmarked.mkdir()
    (unmarked / "run.json").write_text('{"complete": false}\n', encoding="utf-8")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "run.json").write_text('{"compl', encoding="utf-8")
    cases = ((only, "only/run.json: missing"), (tmp, "temporary folder"), (marked_tmp, "temporary folder"),
             (unmarked, 'expected "complete": true'), (broken, "not valid JSON"))
    for folder, match in cases:
        (folder / "metrics.json").write_text(json.dumps(_metrics()), encoding="utf-8")
        for argv in (["check", str(folder), "--golden", str(golden)],
                     ["check", str(folder / "metrics.json"), "--golden", str(golden)],
                     ["check", str(folder), "--golden", str(tmp_path / "new.toml"), "--update"]):
            code, out, err = _run(capsys, argv)
            assert code == 2 and not out and err.count("\n") == 1 and match in err, (argv, err)
    assert not (tmp_path / "new.toml").exists()
    run = _complete_run(tmp_path, "done")
    (run / "metrics.json").write_text(json.dumps(_metrics()), encoding="utf-8")
    code, out, _ = _run(capsys, ["check", str(run / "metrics.json"), "--golden", str(golden)])
    assert code == 0 and "all 1 metrics hold" in out


def test_a_real_run_folder_is_complete_and_its_temporary_folder_is_not(tmp_path, capsys):
    from gradedge.experiments.results import RunDir, incomplete

    with RunDir(tmp_path, "x") as run:
        (run.path / "metrics.json").write_text(json.dumps(_metrics()), encoding="utf-8")
        assert "temporary folder" in incomplete(run.path)
    assert incomplete(run.final) is None
    code, out, _ = _run(capsys, ["check", str(tmp_path / "latest"),
                                 "--golden", str(_golden(tmp_path, '[metrics."gain_all"]\nvalue = 8\n'))])
    assert code == 0 and "hold" in out


def test_check_and_report_name_the_path_given_and_what_it_is(tmp_path, capsys):
    # they once named the parent folder's run.json for a path that did not exist, and called a
    # finished sweep or compare run incomplete
    golden = str(GOLDEN / "small.toml")
    (tmp_path / "afile").write_text("hi", encoding="utf-8")
    compare = _complete_run(tmp_path, "compare")  # a complete run with no metrics.json
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "sweep.json").write_text("{}", encoding="utf-8")
    (sweep / "run.json").write_text("{}", encoding="utf-8")
    cases = [(tmp_path / "nonexist", f"{tmp_path / 'nonexist'}: no such results folder or metrics.json"),
             (tmp_path / "afile", f"{tmp_path / 'afile'}: not in a complete results folder: {tmp_path / 'run.json'}"),
             (compare, f"{compare}: a complete run that wrote no metrics.json"),
             (sweep, f"{sweep}: a sweep's folder, not one run's")]
    for path, words in cases:
        for argv in (["check", str(path), "--golden", golden], ["report", str(path), "--out", str(tmp_path / "rep")]):
            code, out, err = _run(capsys, argv)
            assert code == 2 and out == "" and err.count("\n") == 1 and words in err, (argv, err)
    assert not (tmp_path / "rep").exists()


def test_update_refuses_to_bless_a_run_of_another_experiment_into_an_existing_golden(tmp_path, capsys):
    # it blessed it, keeping the tolerances made for the golden's own experiment
    import shutil

    golden = tmp_path / "small.toml"
    shutil.copy(GOLDEN / "small.toml", golden)
    before = golden.read_text(encoding="utf-8")
    code, _, err = _run(capsys, ["-q", "repeatability", "--scene", "wall", "--no-figures", "--out", str(tmp_path / "w")])
    assert code == 0, err
    code, out, err = _run(capsys, ["check", str(tmp_path / "w" / "latest"), "--golden", str(golden), "--update"])
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert "is not the experiment this golden records" in err and "--golden NEW.toml --update" in err, err
    assert golden.read_text(encoding="utf-8") == before
    # into a new file it is blessed
    code, out, _ = _run(capsys, ["check", str(tmp_path / "w" / "latest"), "--golden", str(tmp_path / "new.toml"),
                                 "--update"])
    assert code == 0 and "blessed" in out


def test_a_missing_golden_without_a_run_says_how_to_make_one(tmp_path, capsys):
    # it said "cannot read config", calling the golden a config
    for extra in ([], ["--update"]):
        code, out, err = _run(capsys, ["check", "--golden", str(tmp_path / "none.toml"), *extra])
        assert code == 2 and out == "" and err.count("\n") == 1, err
        assert "no such golden file; a new one is blessed from a run: gradedge check RUN_DIR" in err, err


def test_a_golden_that_records_no_experiment_is_refused_for_a_check_and_blessed_again(tmp_path, capsys):
    # without [run] a run of another experiment (here other draws) passed it
    code, _, err = _run(capsys, ["-q", "repeatability", "--scene", "small", "--no-figures", "--out", str(tmp_path)])
    assert code == 0, err
    text = (GOLDEN / "small.toml").read_text(encoding="utf-8")
    bare = tmp_path / "bare.toml"
    bare.write_text(text.split("\n[run")[0] + "\n", encoding="utf-8")
    assert "[run" not in bare.read_text()
    code, out, err = _run(capsys, ["check", str(tmp_path / "latest"), "--golden", str(bare)])
    assert code == 2 and "records no experiment ([run] tables)" in err and out == "", err
    code, out, err = _run(capsys, ["check", str(tmp_path / "latest"), "--golden", str(bare), "--update"])
    assert code == 0 and "[run" in bare.read_text(), err
    # and the check names the folder it read (latest is a link: after an interrupted run, the run before)
    code, out, err = _run(capsys, ["check", str(tmp_path / "latest"), "--golden", str(bare)])
    assert code == 0 and out.startswith(f"{(tmp_path / 'latest').resolve()} against {bare}:"), out
