"""gradedge compare: one row per detector on the same scans."""

import csv

import pytest

from gradedge.experiments.tools.compare import COLUMNS, compare_scene, write_compare
from gradedge.experiments.config import ExperimentConfig


def test_compare_table_columns_and_files(tmp_path):
    cfg = ExperimentConfig(scene="small", chance_draws=3)
    result = compare_scene(cfg, ["gradient", "range_jump"])
    # the null control always comes first: what the scans give away without detection
    assert [r["detector"] for r in result.rows] == ["null", "gradient", "range_jump"]
    assert result.rows[0]["gain_all"] == 0
    assert result.rows[0]["kappa"] is None and result.rows[0]["own_features_per_scan"] == 0  # no features: no score
    for row in result.rows:
        assert set(row) == set(COLUMNS)
        assert row["features_per_scan"] > 0 and row["ms_per_scan"] > 0
        assert 0 <= row["precision"] <= 1 and 0 <= row["recall"] <= 1
    assert -1 <= result.rows[1]["kappa_ci95_low"] <= result.rows[1]["kappa"] <= result.rows[1]["kappa_ci95_high"] <= 1
    assert [(p["detector_a"], p["detector_b"]) for p in result.paired] == [("gradient", "range_jump")]
    md, path_csv, paired_csv, png = write_compare(result, tmp_path)
    paired = list(csv.DictReader(paired_csv.open()))
    assert list(paired[0]) == ["detector_a", "detector_b", "kappa_diff", "ci95_low", "ci95_high", "p_value", "windows"]
    text = md.read_text()
    assert "| gradient |" in text and "| range_jump |" in text
    rows = list(csv.DictReader(path_csv.open()))
    assert [r["detector"] for r in rows] == ["null", "gradient", "range_jump"]
    assert png.stat().st_size > 5000


def test_compare_unknown_detector():
    with pytest.raises(ValueError, match="known detectors"):
        compare_scene(ExperimentConfig(scene="small"), ["gradient", "sobel"])


def test_compare_rows_equal_the_single_runs():
    """The compare row of a detector is the repeatability run of that detector."""
    from gradedge.experiments.pipeline.scene_run import run_repeatability

    cfg = ExperimentConfig(scene="small", chance_draws=3)
    row = compare_scene(cfg, ["planar"]).rows[1]
    m = run_repeatability(cfg.replace(detector={"name": "planar"})).metrics()
    assert row["repeated_all"] == m["repeated_all"]
    assert row["chance_all"] == m["chance_repeated_all"]
    assert row["precision"] == m["truth"]["precision"]


def test_cli_compare_on_a_scene(tmp_path, capsys):
    from gradedge.experiments import cli

    code = cli.main(["compare", "--scene", "small", "--detectors", "gradient,breakpoint", "--quiet",
                     "--out", str(tmp_path / "a")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "| gradient |" in out and "| breakpoint |" in out
    assert (tmp_path / "a" / "latest" / "compare.md").is_file()
    code = cli.main(["compare", "--scene", "small", "--detectors", "gradient,nope", "--quiet",
                     "--out", str(tmp_path / "c")])
    assert code == 2 and "known detectors" in capsys.readouterr().err
    code = cli.main(["compare", "--scene", "small", "--detectors", "", "--quiet", "--out", str(tmp_path / "d")])
    assert code == 2 and "no detectors" in capsys.readouterr().err


def test_cli_compare_on_a_log(fr079, tmp_path, capsys):
    from gradedge.experiments import cli
    from gradedge.io import read_scans, write_carmen

    # a small real log: the first 60 scans of fr079, written back as CARMEN
    scans = read_scans(fr079).scans[:60]
    log = tmp_path / "short.log"
    write_carmen(log, scans)
    code = cli.main(["compare", "--log", str(log), "--detectors", "gradient,planar", "--quiet",
                     "--out", str(tmp_path / "b")])
    out, err = capsys.readouterr()
    assert code == 0, err
    rows = list(csv.DictReader((tmp_path / "b" / "latest" / "compare.csv").open()))
    assert [r["detector"] for r in rows] == ["null", "gradient", "planar"]
    assert rows[0]["precision"] == ""  # no truth on real data


def test_compare_log_same_table_in_parallel(tmp_path):
    """The detectors of a log comparison run in worker processes; the table is the same."""
    import math

    import gradedge.io as gio
    from gradedge.experiments.tools.compare import compare_log
    from gradedge.experiments.run_config import RunConfig
    from tests.integration.test_real import make_scans

    log = tmp_path / "room.log"
    gio.write_carmen(log, make_scans(), no_return_code=81.91)
    run = RunConfig(experiment=ExperimentConfig(chance_draws=5), log=str(log))
    serial = compare_log(run, ["gradient", "range_jump"], workers=1)
    parallel = compare_log(run, ["gradient", "range_jump"], workers=2)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "ms_per_scan"} for r in rows]
    assert strip(serial.rows) == strip(parallel.rows)
    assert [r["detector"] for r in parallel.rows] == ["null", "gradient", "range_jump"]
    assert all(math.isfinite(r["ms_per_scan"]) for r in parallel.rows)
    with pytest.raises(ValueError, match="workers"):
        compare_log(run, ["gradient"], workers=0)


def test_cli_compare_sets_one_detector_by_its_name(tmp_path, capsys, monkeypatch):
    """--set NAME.KEY sets that detector alone; a bare detector.KEY for several is refused."""
    import json

    from gradedge.experiments import cli
    from gradedge.experiments.pipeline import experiment

    ran = {}

    original = experiment.run_experiment

    def spy(cfg, **kw):
        ran[cfg.experiment.detector.name] = cfg.experiment.detector
        return original(cfg, **kw)

    monkeypatch.setattr(experiment, "run_experiment", spy)
    base = ["compare", "--scene", "small", "--quiet", "--set", "experiment.chance_draws=3"]
    code = cli.main([*base, "--detectors", "gradient,planar,range_jump", "--set", "planar.gate=3",
                     "--set", "gradient.gate=12", "--set", "range_jump.params.relative=true", "--out", str(tmp_path / "a")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert ran["planar"].gate == 3.0 and ran["gradient"].gate == 12.0 and ran["range_jump"].params == {"relative": True}
    saved = json.loads((tmp_path / "a" / "latest" / "run.json").read_text())["detector_config"]
    assert saved["planar"]["gate"] == 3.0 and saved["gradient"]["gate"] == 12.0
    # one compared detector: detector.KEY is that detector's (it once went to gradient and was dropped)
    ran.clear()
    code = cli.main([*base, "--detectors", "planar", "--set", "detector.gate=3", "--out", str(tmp_path / "b")])
    assert code == 0, capsys.readouterr().err
    assert ran["planar"].gate == 3.0
    # several: which one? refused before any scan, in one line that says how
    ran.clear()
    code = cli.main([*base, "--detectors", "gradient,planar,range_jump", "--set", "detector.gate=3",
                     "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and ran == {}
    assert "--set detector.gate: compare runs 3 detectors (gradient, planar, range_jump)" in err
    assert "--set gradient.gate=VALUE" in err
    for argv, words in ((["--detectors", "gradient,gradient"], "gradient named more than once"),
                        (["--detectors", "gradient,planar", "--set", "planar.name=x"], "--set planar.name"),
                        (["--detectors", "gradient,planar", "--set", "planar.gaet=3"], "gaet"),
                        (["--detectors", "gradient", "--set", "detector.name=planar"], "--set detector.name")):
        code = cli.main([*base, *argv, "--out", str(tmp_path / "d")])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and words in err, err
    assert ran == {}


def test_compare_refuses_a_detector_named_twice():
    with pytest.raises(ValueError, match="gradient named more than once"):
        compare_scene(ExperimentConfig(scene="small"), ["gradient", "planar", "gradient"])


def test_a_compares_saved_config_reruns_the_comparison(tmp_path, capsys):
    # its [compare] table holds the detectors and each one's own --set: without it, the
    # rerun compared every detector, and planar at its default gate
    from gradedge.experiments import cli

    argv = ["-q", "compare", "--scene", "small", "--detectors", "gradient,planar", "--set", "planar.gate=3",
            "--set", "experiment.chance_draws=10"]
    assert cli.main([*argv, "--out", str(tmp_path / "a")]) == 0
    first = tmp_path / "a" / "latest"
    assert cli.main(["-q", "compare", "--config", str(first / "config.toml"), "--out", str(tmp_path / "b")]) == 0
    again = tmp_path / "b" / "latest"
    assert (first / "compare.csv").read_bytes() == (again / "compare.csv").read_bytes()
    assert (first / "config.toml").read_bytes() == (again / "config.toml").read_bytes()
    assert 'sets = ["planar.gate=3"]' in (first / "config.toml").read_text()
    # a single run reads the same file (its [detector] table), leaving [compare] to compare
    assert cli.main(["-q", "repeatability", "--config", str(first / "config.toml"), "--no-figures",
                     "--out", str(tmp_path / "c")]) == 0
    capsys.readouterr()
