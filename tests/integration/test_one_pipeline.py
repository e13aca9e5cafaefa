"""One pipeline for every source: every run command on a 2-D scene, a multi-beam scene and a
log goes through run_experiment, reads and saves one config schema (RunConfig), and takes
the same flags."""

from __future__ import annotations

import json

import pytest

from gradedge.experiments import cli
from gradedge.experiments.config import ConfigError, ExperimentConfig, dump_toml
from gradedge.experiments.pipeline.experiment import run_experiment, shared_windows
from gradedge.experiments.run_config import RunConfig, SensorTable, load_run_config

FAST_3D = ["--set", "experiment.chance_draws=10", "--scene", "small"]


def _run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_repeatability_with_a_sensor_is_repeatability3d(tmp_path, capsys):
    """``repeatability --sensor P`` and ``repeatability3d`` are one run: the same bytes."""
    _run(["repeatability", *FAST_3D, "--sensor", "vlp16", "--no-figures", "--quiet", "--out", str(tmp_path / "a")],
         capsys)
    _run(["repeatability3d", *FAST_3D, "--no-figures", "--quiet", "--out", str(tmp_path / "b")], capsys)
    a, b = tmp_path / "a" / "latest", tmp_path / "b" / "latest"
    assert (a / "metrics.json").read_bytes() == (b / "metrics.json").read_bytes()
    assert (a / "config.toml").read_bytes() == (b / "config.toml").read_bytes()
    m = json.loads((a / "metrics.json").read_text())
    assert m["dimension"] == 3 and m["sensor"]["name"] == "vlp16"


def test_repeatability3d_takes_config_set_format_and_dpi(tmp_path, capsys):
    out = _run(["repeatability3d", *FAST_3D, "--set", "detector.gate=4", "--format", "svg", "--dpi", "80",
                "--quiet", "--out", str(tmp_path / "a")], capsys)
    run = tmp_path / "a" / "latest"
    assert (run / "repeatability3d.svg").read_text(encoding="utf-8").lstrip().startswith("<?xml")
    assert not (run / "repeatability3d.png").exists()
    saved = load_run_config(run / "config.toml")
    assert saved.kind == "scene3d" and saved.experiment.detector.gate == 4.0 and saved.experiment.chance_draws == 10
    assert "vlp16 (16 rings) on small" in out
    # the saved config reruns the run, byte for byte
    _run(["repeatability", "--config", str(run / "config.toml"), "--no-figures", "--quiet", "--out",
          str(tmp_path / "b")], capsys)
    assert (tmp_path / "b" / "latest" / "metrics.json").read_bytes() == (run / "metrics.json").read_bytes()
    # and the gate reached the detector: the default gate gives other features
    _run(["repeatability3d", *FAST_3D, "--no-figures", "--quiet", "--out", str(tmp_path / "c")], capsys)
    default = json.loads((tmp_path / "c" / "latest" / "metrics.json").read_text())
    gated = json.loads((run / "metrics.json").read_text())
    assert default["features_per_pose"] != gated["features_per_pose"]
    assert gated["config"]["gate"] == 4.0 and "gate" not in default["config"]


def test_the_detector_flag_then_its_gate_apply_in_3d(tmp_path, capsys):
    _run(["repeatability3d", *FAST_3D, "--detector", "planar", "--set", "detector.gate=3", "--no-figures", "--quiet",
          "--out", str(tmp_path)], capsys)
    m = json.loads((tmp_path / "latest" / "metrics.json").read_text())
    assert m["config"]["detector"] == "planar" and m["config"]["gate"] == 3.0


def test_compare_runs_3d_and_its_rows_are_the_single_runs(tmp_path, capsys):
    out = _run(["compare", *FAST_3D, "--sensor", "vlp16", "--detectors", "gradient,range_jump", "--quiet",
                "--format", "svg", "--out", str(tmp_path)], capsys)
    assert "| range_jump |" in out
    run = tmp_path / "latest"
    assert (run / "compare.svg").exists() and load_run_config(run / "config.toml").kind == "scene3d"
    import csv

    with open(run / "compare.csv", newline="", encoding="utf-8") as fh:
        rows = {r["detector"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {"null", "gradient", "range_jump"}
    config = load_run_config(None, ["experiment.chance_draws=10", 'sensor.preset="vlp16"'], scene="small")
    for name in ("gradient", "range_jump"):  # range_jump's features here are all free edges: no score
        single = run_experiment(config.replace(experiment={"detector": {"name": name}})).metrics()
        assert rows[name]["gain_all"] == str(single["gain_all"])
        kappa = single["repeatability"]["headline"]["kappa"]
        assert rows[name]["kappa"] == ("" if kappa is None else repr(kappa))
    assert rows["gradient"]["kappa"] != "" and rows["range_jump"]["kappa"] == ""


def test_a_sweep_spec_with_a_sensor_runs_3d(tmp_path):
    pytest.importorskip("dask")
    from gradedge.experiments.tools.sweep.runner import run_sweep
    from gradedge.experiments.tools.sweep.spec import load_spec

    spec_path = tmp_path / "spec.toml"
    spec_path.write_text('[sweep]\nscene = "small"\nsensor = "vlp16"\nseeds = [0]\n'
                         'set = ["experiment.chance_draws=5"]\n[sweep.grid]\n"detector.gate" = [8.0, 30.0]\n',
                         encoding="utf-8")
    spec = load_spec(spec_path)
    assert spec.base["sensor"]["preset"] == "vlp16" and not spec.log
    result = run_sweep(spec, tmp_path / "out", figures=False)
    rows = list(result.rows.values())
    assert len(rows) == 2 and result.n_errors == 0
    gains = {float(r["detector.gate"]): float(r["gain_all"]) for r in rows}
    direct = {g: float(run_experiment(load_run_config(None, ["experiment.chance_draws=5", f"detector.gate={g}"],
                                                      scene="small", sensor="vlp16")).metrics()["gain_all"])
              for g in (8.0, 30.0)}
    assert gains == direct and len(set(gains.values())) == 2  # the gate reaches the 3-D detector


def test_one_schema_reads_back_as_each_run_and_refuses_what_a_source_would_not_use(tmp_path):
    scene2d, scene3d, log = RunConfig(), RunConfig(sensor=SensorTable()), RunConfig(log="x.log")
    # a 2-D run's file as it always was, and the protocol's table
    assert scene2d.to_dict() == {**ExperimentConfig().to_dict(), "protocol": scene2d.protocol.to_dict()}
    assert "ladar" not in scene3d.to_dict() and scene3d.to_dict()["sensor"]["preset"] == "vlp16"
    assert {"scene", "scene_sha256"}.isdisjoint(log.to_dict()["experiment"]) and "ladar" not in log.to_dict()
    for config in (scene2d, scene3d, log):
        path = tmp_path / f"{config.kind}.toml"
        path.write_text(dump_toml(config.to_dict()), encoding="utf-8")
        again = load_run_config(path)
        assert again.kind == config.kind and again.to_dict() == config.to_dict()
    with pytest.raises(ConfigError, match=r"\[sensor\].*preset"):
        RunConfig.from_dict({"sensor": {"height": 2.0}})
    with pytest.raises(ConfigError, match="log run only"):
        load_run_config(None, ["windows.spacing=2"])
    with pytest.raises(ConfigError, match="unknown sensor preset 'lidar'"):
        load_run_config(None, sensor="lidar")
    with pytest.raises(ConfigError, match="exclude each other"):
        load_run_config(None, scene="small", log="x.log")


def test_an_older_3d_config_is_read_as_the_run_it_was(tmp_path):
    """A 3-D run's config.toml of the older schema (one [repeatability3d] table) still reruns."""
    old = tmp_path / "old.toml"
    old.write_text('[repeatability3d]\nscene = "small"\nsensor = "vlp16"\nsensor_height = 2.0\ndetector = "planar"\n'
                   'gate = 4.0\nseed = 3\nradius = 1.0\nradii = [0.5, 1.0]\ndraws = 7\ncrease_deg = 50.0\n'
                   'tolerance = 0.25\nbackend = "pybullet"\nblock = 32\n', encoding="utf-8")
    c = load_run_config(old)
    e, s = c.experiment, c.sensor
    assert c.kind == "scene3d" and (s.preset, s.height, s.crease_deg, s.block) == ("vlp16", 2.0, 50.0, 32)
    assert (e.detector.name, e.detector.gate, e.seed, e.radii, e.chance_draws, e.truth_tolerance) == \
        ("planar", 4.0, 3, (0.5, 1.0), 7, 0.25)


def test_shared_windows_give_each_detector_the_run_it_gets_alone():
    config = RunConfig(ExperimentConfig(scene="small", chance_draws=5))
    shared = shared_windows(config)
    for name in ("null", "gradient"):
        c = config.replace(experiment={"detector": {"name": name}})
        assert run_experiment(c, shared=shared).metrics() == run_experiment(c).metrics()


def test_a_sequence_of_poses_runs_in_windows_of_nearby_poses(tmp_path, capsys):
    """``protocol.poses_per_window``: outdoor_3d's six poses as two windows of three, each at
    every realisation: pairs only within a window, the paper's counts the first window's
    (``benchmarks/three_d_poses.py`` measures what it does for memory)."""
    _run(["repeatability3d", "--scene", "outdoor_3d", "--set", "experiment.chance_draws=10", "--set",
          "protocol.poses_per_window=3", "--no-figures", "--quiet", "--out", str(tmp_path)], capsys)
    run = tmp_path / "latest"
    saved = load_run_config(run / "config.toml")
    m = json.loads((run / "metrics.json").read_text())
    assert saved.protocol.poses_per_window == 3 and m["repeatability"]["windows"] == 2 * saved.protocol.repeats
    assert m["n_poses"] == 3 and len(m["features_per_pose"]) == 3
    assert 0 < m["repeatability"]["headline"]["pairs"] <= 3 * m["repeatability"]["windows"]  # 0-1, 0-2, 1-2
    assert m["repeatability"]["by_separation"]["distance_m"]  # the separation of each pair within a window


def test_a_3d_runs_paper_counts_beside_its_protocol_give_the_sequential_numbers(tmp_path, capsys, monkeypatch):
    """The paper's 3-D counts (window 0) run in a second thread beside the protocol's
    windows (pipeline.experiment._beside); one thread runs them first, as before: the
    same bytes."""
    out = []
    for threads in ("2", "1"):
        monkeypatch.setenv("GRADEDGE_THREADS", threads)
        _run(["repeatability3d", *FAST_3D, "--no-figures", "--quiet", "--out", str(tmp_path / threads)], capsys)
        out.append((tmp_path / threads / "latest" / "metrics.json").read_bytes())
    assert out[0] == out[1]


def test_repeatability3d_refuses_a_2d_runs_config(tmp_path, capsys):
    # it ran the 2-D experiment the file holds, without a word
    from gradedge.experiments import cli

    assert cli.main(["repeatability", "--scene", "small", "--quiet", "--no-figures", "--out", str(tmp_path / "2d")]) == 0
    saved = tmp_path / "2d" / "latest" / "config.toml"
    out = tmp_path / "3d"
    assert cli.main(["repeatability3d", "--config", str(saved), "--quiet", "--no-figures", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "a 2-D run ([ladar], no [sensor]); repeatability3d runs a multi-beam sensor" in err and not out.exists()


def test_a_3d_run_takes_the_seed_its_config_gives_the_detector(tmp_path, capsys):
    # as a 2-D run does: the random control's paper counts move with detector.params.seed
    counts = []
    for k, seed in enumerate((1, 5, 5)):
        _run(["repeatability", *FAST_3D, "--sensor", "vlp16", "--detector", "random", "--set",
              f"detector.params.seed={seed}", "--no-figures", "--quiet", "--out", str(tmp_path / str(k))], capsys)
        m = json.loads((tmp_path / str(k) / "latest" / "metrics.json").read_text())
        counts.append((m["features_per_pose"], m["repeated_all"]))
    assert counts[0] != counts[1] and counts[1] == counts[2]
