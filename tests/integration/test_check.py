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
def test_shipped_scenes_hold_their_golden_metrics(golden):
    """A change that worsens a shipped scene's default run beyond its tolerance fails here;
    bless an intended change with ``gradedge check RUN --golden FILE --update``."""
    from gradedge.experiments.pipeline.scene_run import run_repeatability

    metrics = json.loads(json.dumps(run_repeatability(ExperimentConfig(scene=golden.stem)).metrics()))
    rows = check(metrics, golden)
    assert rows and all(r.holds for r in rows), "\n" + format_table(rows)


def test_goldens_exist_for_every_scene_with_poses():
    import gradedge.scenes as scenes

    with_poses = {name for name in scenes.available() if len(scenes.load(name).poses) >= 2}
    assert {p.stem for p in GOLDEN.glob("*.toml")} == with_poses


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
