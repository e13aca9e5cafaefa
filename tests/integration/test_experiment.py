"""The repeatability pipeline and the CLI, on small scenes."""

import json
import math

import numpy as np
import pytest

import gradedge as ge
from gradedge.experiments import cli
from gradedge.experiments.cli import cmd_list, cmd_repeatability
from gradedge.experiments.config import ConfigError, ExperimentConfig, dump_toml, load_config
from gradedge.experiments.pipeline.scene_run import run_repeatability
from gradedge.experiments.scoring.features import features_from_events

METRIC_KEYS = {"repeatability", "paper_count", "scene", "detector", "poses", "radius_m", "features_per_pose",
               "repeated_all", "chance_repeated_all", "by_radius", "truth", "variants"}


def _run_cli(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def small_result():
    return run_repeatability(ExperimentConfig(scene="small", chance_draws=5))


def test_small_run_metrics_have_the_issue_keys(small_result):
    m = small_result.metrics()
    assert METRIC_KEYS <= set(m)
    assert m["scene"] == "small" and m["detector"] == "gradient"
    assert len(m["features_per_pose"]) == 2 and all(k > 0 for k in m["features_per_pose"])
    assert [r["radius_m"] for r in m["by_radius"]] == [0.1, 0.2, 0.5, 1.0]
    assert set(m["variants"]) == {"far_side", "gradient_only"}
    assert {"precision", "recall", "f1", "by_label", "by_class"} <= set(m["truth"])
    # counts are consistent with the association they come from
    a = small_result.association()
    assert m["repeated_all"] == int(np.sum(a.sizes == 2)) == a.repeated_all
    json.dumps(m, allow_nan=False)  # no NaN/inf leaks into metrics.json


def test_features_placement_sides_and_gaps():
    b = np.arange(40)
    r = np.where(b < 20, 10.0, 20.0)
    r[30:33] = np.inf
    scan = ge.Scan(r, np.full(40, 1e-6), 0.0, 0.01, pose=(0.0, 0.0, 0.0))
    res = ge.detect_scan(scan)
    near = features_from_events(scan, res, "near", gaps=True)
    far = features_from_events(scan, res, "far", gaps=True)
    none = features_from_events(scan, res, "near", gaps=False)
    assert near.index.tolist() == [19, 29, 33] and near.kind.tolist() == ["gradient", "gap", "resume"]
    assert far.index.tolist() == [20, 29, 33]
    assert none.index.tolist() == [19]
    np.testing.assert_allclose(near.xy[0], [10 * math.cos(0.19), 10 * math.sin(0.19)])


def test_nan_gaps_are_not_sky_edges():
    r = np.full(30, 10.0)
    r[10:12] = np.nan
    scan = ge.Scan(r, np.full(30, 1e-6), 0.0, 0.01, pose=(0.0, 0.0, 0.0))
    feats = features_from_events(scan, ge.detect_scan(scan), "near", gaps=True)
    assert len(feats) == 0


def test_cli_repeatability_writes_results_and_is_deterministic(tmp_path, capsys):
    argv = ["repeatability", "--scene", "small", "--quiet", "--no-figures"]
    code, out, err = _run_cli(argv + ["--out", str(tmp_path / "a")], capsys)
    assert code == 0, err
    assert "all 2 poses" in out and "chance" in out
    code, _, err = _run_cli(argv + ["--out", str(tmp_path / "b")], capsys)
    assert code == 0, err
    run_a, run_b = (tmp_path / "a" / "latest"), (tmp_path / "b" / "latest")
    for name in ("config.toml", "metrics.json", "features.csv", "run.json"):
        assert (run_a / name).is_file()
    assert (run_a / "metrics.json").read_bytes() == (run_b / "metrics.json").read_bytes()
    assert (run_a / "features.csv").read_bytes() == (run_b / "features.csv").read_bytes()
    # the saved config reproduces the run (its scene pinned: the file's hash saved)
    again = load_config(run_a / "config.toml")
    assert again.to_dict() == load_config(None, scene="small").pinned().to_dict()
    header = (run_a / "features.csv").read_text().splitlines()[0].split(",")
    assert {"pose", "sample_index", "bearing_rad", "range_m", "x_m", "y_m", "D", "group", "truth"} <= set(header)


def test_cli_repeatability_figures(tmp_path, capsys):
    code, _, err = _run_cli(["repeatability", "--scene", "small", "--quiet", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    for name in ("fig11_plan_view.png", "fig12_repeatability.png", "fig7_range_bearing.png"):
        assert (tmp_path / "latest" / name).stat().st_size > 10_000


def test_different_seed_changes_the_numbers(tmp_path):
    a = run_repeatability(ExperimentConfig(scene="small", chance_draws=5, seed=0)).metrics()
    b = run_repeatability(ExperimentConfig(scene="small", chance_draws=5, seed=1)).metrics()
    assert a["by_radius"] != b["by_radius"] or a["features_per_pose"] != b["features_per_pose"] \
        or a["truth"] != b["truth"]


@pytest.mark.parametrize("argv,needle", [
    (["repeatability", "--scene", "atlantis"], "available"),
    (["repeatability", "--scene", "small", "--detector", "canny"], "known detectors"),
    (["repeatability", "--scene", "small", "--radius", "-1"], "radius"),
    (["scan", "--scene", "small", "--pose-deg", "6,-2,0"], "inside"),
    (["scan", "--scene", "small", "--pose", "6,-2,0"], "use --pose-deg 6,-2,0"),
    (["scan", "--scene", "small", "--pose-deg", "6,-2"], "x,y,heading_deg"),
    (["scan", "--scene", "small", "--pose-deg", "6,nan,0"], "finite"),
    (["scan", "--scene", "small", "--pose", "7"], "out of range"),
    (["detect", "no-such-file.npz"], "no such scan file"),
])
def test_cli_errors_are_one_line(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _run_cli(argv + (["--quiet"] if argv[0] == "repeatability" else []), capsys)
    assert code == 2
    lines = [l for l in err.strip().splitlines() if l.startswith("gradedge")]
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err


def test_cli_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code, _, err = _run_cli(["repeatability", "--scene", "small", "--quiet", "--out", str(blocker / "sub")], capsys)
    assert code == 2 and "cannot write results" in err


@pytest.mark.parametrize("text,needle", [
    ("[experiment]\nradius = 'far'\n", "[experiment]: radius"),
    ("[experiment]\nspeed = 3\n", "[experiment]: speed"),
    ("[detector]\nname = 'x'\n", "[detector]: name"),
    ("[features]\nside = 'left'\n", "[features]: side"),
    ("[ladar]\nwarp = 1\n", "[ladar]"),
    ("[bogus]\n", "[bogus]"),
    ("this is not toml = = \n", "not valid TOML"),
])
def test_malformed_config_names_file_table_and_key(tmp_path, text, needle, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(path) in str(info.value) and needle in str(info.value)
    code, _, err = _run_cli(["repeatability", "--config", str(path), "--quiet"], capsys)
    assert code == 2 and needle in err


def test_config_dump_round_trips(capsys, tmp_path):
    from gradedge.experiments.run_config import load_run_config

    code, out, _ = _run_cli(["config", "dump"], capsys)
    assert code == 0
    # every table of a run's config.toml, the protocol's too (it once printed the first six)
    assert out == dump_toml(load_run_config().to_dict()) and "[protocol]" in out
    path = tmp_path / "dumped.toml"
    path.write_text(out, encoding="utf-8")
    assert load_run_config(path).to_dict() == load_run_config().to_dict()
    # -q is errors only, but the TOML is this command's output, not a message
    assert _run_cli(["-q", "config", "dump"], capsys)[1] == out
    code, names, _ = _run_cli(["-q", "list", "scenes"], capsys)
    assert code == 0 and "paper_outdoor" in names.split()


def test_scan_and_detect_round_trip(tmp_path, capsys):
    path = tmp_path / "s.npz"
    code, _, err = _run_cli(["scan", "--scene", "small", "--out", str(path), "--seed", "3"], capsys)
    assert code == 0, err
    from gradedge.experiments.sources.scanfile import load_scan

    scan = load_scan(path)
    assert len(scan) == 1440 and scan.pose == (0.0, 0.0, 0.0) and scan.true_range is not None
    code, out, err = _run_cli(["detect", str(path), "--out", str(tmp_path / "res")], capsys)
    assert code == 0, err
    rows = (tmp_path / "res" / "latest" / "events.csv").read_text().splitlines()
    res = ge.detect_scan(scan)
    assert len(rows) == 1 + len(res.events)
    assert f"{res.indices.size} features" in out
    # --set on detect reaches the [detector] table and is saved in the folder's config.toml
    code, out, err = _run_cli(["detect", str(path), "--set", "detector.gate=4", "--out", str(tmp_path / "low")], capsys)
    assert code == 0, err
    low = ge.detect_scan(scan, gate=4.0)
    assert f"{low.indices.size} features" in out and low.indices.size > res.indices.size
    assert load_config_text(tmp_path / "low" / "latest" / "config.toml")["detector"]["gate"] == 4.0
    assert (tmp_path / "low" / "latest" / "run.json").is_file()
    code, _, err = _run_cli(["detect", str(path), "--set", "ladar.sub_rays=3", "--out", str(tmp_path)], capsys)
    assert code == 2 and "only [detector] keys" in err


def load_config_text(path):
    import tomllib

    return tomllib.loads(path.read_text(encoding="utf-8"))


def test_switching_detector_takes_its_own_gate():
    base = ExperimentConfig()
    assert base.replace(detector={"name": "breakpoint"}).detector.kwargs() == {"gate": 1.0}
    assert base.replace(detector={"name": "split_merge"}).detector.kwargs() == {"gate": 3.0}
    assert base.replace(detector={"name": "planar", "gate": 16.0}).detector.kwargs() == {"gate": 16.0}
    with pytest.raises(ConfigError, match="zap"):
        base.replace(detector={"name": "planar", "params": {"zap": 1}})


@pytest.mark.parametrize("name", ["range_jump", "breakpoint", "curvature", "split_merge", "planar"])
def test_every_registered_detector_runs_the_experiment(name):
    m = run_repeatability(ExperimentConfig(scene="small", chance_draws=3).replace(detector={"name": name})).metrics()
    assert m["detector"] == name and sum(m["features_per_pose"]) > 0


def test_update_option_only_for_the_gradient_family(tmp_path, capsys):
    path = tmp_path / "s.npz"
    assert cli.main(["scan", "--scene", "small", "--out", str(path)]) == 0
    capsys.readouterr()
    code = cli.main(["detect", str(path), "--detector", "planar", "--update", "both", "--out", str(tmp_path)])
    assert code == 2 and "--update applies to the gradient detectors" in capsys.readouterr().err
    assert cli.main(["detect", str(path), "--detector", "unscented", "--update", "nearer",
                     "--out", str(tmp_path)]) == 0


def test_results_json_cleans_arrays_and_nan(tmp_path):
    from gradedge.experiments.results import write_json

    write_json(tmp_path / "m.json", {"a": np.array([1.0, np.nan]), "b": np.float64(np.inf), "c": np.int64(3)})
    assert json.loads((tmp_path / "m.json").read_text()) == {"a": [1.0, None], "b": None, "c": 3}


def test_set_overrides_dotted_keys_typed_and_checked_like_the_toml():
    from gradedge.experiments.config import apply_sets, parse_set
    from gradedge.experiments.run_config import load_run_config

    cfg = load_config(None, ["detector.gate=12", "ladar.noise.sigma0=0.01", "experiment.radii=[0.5, 1.0]",
                             "features.gaps=false"])
    assert cfg.detector.gate == 12.0 and cfg.ladar_config().noise.sigma0 == 0.01
    assert cfg.radii == (0.5, 1.0) and cfg.features.gaps is False
    # a TOML file first, then --set, then the flags
    assert load_config(None, ["experiment.seed=3"], seed=5).seed == 5
    # another detector: its own gate and parameters, unless set too
    assert load_config(None, ["detector.name=planar"]).detector.gate == 9.0
    assert load_config(None, ["detector.name=planar", "detector.gate=4"]).detector.gate == 4.0
    assert parse_set("detector.name=planar") == (["detector", "name"], "planar")
    assert parse_set("a.b=[1, 2]") == (["a", "b"], [1, 2])
    for bad, match in (("detector.gaet=1", "gaet: unknown key"), ("detector.gate=abc", "expected a number"),
                       ("nonsense=1", "unknown table"), ("detector.gate", "expected KEY=VALUE"),
                       ("ladar.noise=1", "that is a table"), ("detector.gate.x=1", "is a value, not a table")):
        with pytest.raises(ConfigError, match=match):
            load_config(None, [bad])
    assert apply_sets({"a": {"b": 1}}, []) == {"a": {"b": 1}}
    log = load_run_config(None, ["windows.spacing=2.5", "log.range_sigma=0.02", "detector.gate=20"], log="x.log")
    assert log.kind == "log" and log.windows.spacing == 2.5 and log.read.range_sigma.sigma0 == 0.02 and log.experiment.detector.gate == 20


def test_cli_set_is_saved_in_the_resolved_config(tmp_path, capsys):
    code = cli.main(["repeatability", "--scene", "small", "--set", "detector.gate=12", "--set",
                     "experiment.chance_draws=3", "--quiet", "--no-figures", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    saved = load_config(tmp_path / "latest" / "config.toml")
    assert saved.detector.gate == 12.0 and saved.chance_draws == 3
    code = cli.main(["repeatability", "--scene", "small", "--set", "detector.gaet=12", "--quiet", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "gaet: unknown key" in err and err.count("\n") == 1


def test_cli_list(capsys):
    assert cli.main(["list", "detectors"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names == sorted(ge.DETECTORS)
    assert cli.main(["list", "scenes"]) == 0
    out = capsys.readouterr().out
    assert "paper_outdoor" in out and "5 poses" in out


def test_cli_reports_a_bug_in_one_line_and_the_traceback_under_v(monkeypatch, capsys):
    import gradedge

    def broken(args):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(cmd_list, "cmd_list", broken)
    assert cli.main(["list", "scenes"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "ZeroDivisionError: boom" in err and "-v" in err
    assert cli.main(["-v", "list", "scenes"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: boom" in err
    # the user errors share one base class
    from gradedge.experiments.config import ConfigError
    from gradedge.experiments.results import ResultsError
    from gradedge.io import LogError

    assert all(issubclass(e, gradedge.GradedgeError) for e in (ConfigError, ResultsError, LogError))


def test_verbosity_flags_go_through_logging(tmp_path, capsys):
    # -v: the stage timings as a DEBUG line of the "gradedge" logger; default: none;
    # -q: nothing at all on stderr (no progress bar either); both: a usage error.
    args = ["repeatability", "--scene", "small", "--no-figures", "--out", str(tmp_path)]
    assert cli.main(["-v", *args]) == 0
    err = capsys.readouterr().err
    assert "gradedge: debug: timings: simulate" in err
    assert cli.main(args) == 0
    assert "debug" not in capsys.readouterr().err
    assert cli.main(["-q", *args]) == 0
    out = capsys.readouterr()
    assert out.err == "" and out.out == ""  # errors only: no table, no summary
    assert (tmp_path / "latest" / "metrics.json").is_file()  # the results are written all the same
    assert cli.main(["-q", "repeatability", "--scene", "nosuch", "--out", str(tmp_path)]) == 2
    out = capsys.readouterr()
    assert out.out == "" and out.err.startswith("gradedge: error:")  # errors still reach stderr
    with pytest.raises(SystemExit):
        cli.main(["-q", "-v", *args])


def test_results_warning_is_one_logged_line(tmp_path, capsys):
    # `latest` a regular file: left alone, with one warning line through the logger,
    # silenced by -q.
    (tmp_path / "latest").write_text("mine")
    args = ["repeatability", "--scene", "small", "--no-figures", "--quiet", "--out", str(tmp_path)]
    assert cli.main(["-q", *args]) == 0
    assert capsys.readouterr().err == ""
    assert cli.main(args) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("gradedge: warning: ") and "latest" in lines[0]
    assert (tmp_path / "latest").read_text() == "mine"


def test_missing_optional_dependency_names_its_extra(monkeypatch, capsys):
    # A harness dependency that is not installed: one line naming it and the extra.
    def needs_pybullet(args):
        raise ModuleNotFoundError("No module named 'pybullet'", name="pybullet")

    monkeypatch.setattr(cmd_repeatability, "cmd_repeatability", needs_pybullet)
    parser = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda command=None: _with_func(parser(command), needs_pybullet))
    assert cli.main(["repeatability"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err == ("gradedge: error: `gradedge repeatability` needs pybullet, which is not installed: "
                   "pip install 'gradedge[sim]' (or 'gradedge[all]')")


def _with_func(parser, func):
    for action in parser._subparsers._group_actions:
        action.choices["repeatability"].set_defaults(func=func)
    return parser


def test_scan_pose_deg_is_the_scene_pose_in_degrees(tmp_path, capsys):
    # small's pose 1 is [1.0, -0.5, 20.0] in its file (heading in degrees): the same
    # pose given as --pose-deg gives the same scan, sample for sample.
    from gradedge.experiments.sources.scanfile import load_scan

    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    assert cli.main(["scan", "--scene", "small", "--pose", "1", "--out", str(a)]) == 0
    assert cli.main(["scan", "--scene", "small", "--pose-deg", "1,-0.5,20", "--out", str(b)]) == 0
    sa, sb = load_scan(a), load_scan(b)
    assert sa.pose == sb.pose and math.isclose(sa.pose[2], math.radians(20.0))
    assert np.array_equal(sa.ranges, sb.ranges, equal_nan=True)


def _choices(parser):
    return set(parser._subparsers._group_actions[0].choices)


def test_a_command_of_the_cli_module_builds_its_parser_without_the_other_modules():
    import subprocess
    import sys

    assert cli._command_of(["-v", "repeatability", "--scene", "wall"]) == "repeatability"
    assert cli._command_of(["-q", "figures"]) == "figures"
    assert cli._command_of(["--help"]) is None and cli._command_of([]) is None
    every = set(cli._OWN_COMMANDS) | {name for name, _ in cli._COMMAND_MODULES}
    assert _choices(cli.build_parser()) == every == _choices(cli.build_parser("figurs"))  # help, typos: all
    assert _choices(cli.build_parser("repeatability")) == set(cli._OWN_COMMANDS)
    argv = ["repeatability", "--scene", "small", "--set", "a.b=1", "--dpi", "80", "--no-figures"]
    lazy, full = cli.build_parser("repeatability").parse_args(argv), cli.build_parser().parse_args(argv)
    assert vars(lazy) == vars(full)
    modules = [m for _, m in cli._COMMAND_MODULES]
    code = ("import sys; from gradedge.experiments import cli; cli.build_parser(cli._command_of(sys.argv[1:]))"
            ".parse_args(sys.argv[1:]); print(sorted(m for m in %r if m in sys.modules))" % (modules,))
    out = subprocess.run([sys.executable, "-c", code, "repeatability", "--no-figures"], capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"
    out = subprocess.run([sys.executable, "-c", code, "sweep", "spec.toml"], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == str(sorted(modules))


def test_only_the_program_tunes_and_freezes_the_gc(monkeypatch, capsys):
    import gc
    import signal
    import sys

    frozen, thresholds = [], []
    monkeypatch.setattr(gc, "freeze", lambda: frozen.append(True))
    monkeypatch.setattr(gc, "set_threshold", lambda *t: thresholds.append(t))
    # what the program sets up for itself (an unraisable hook, a SIGTERM handler) is put
    # back afterwards, for the tests this process runs next
    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)
    sigterm = signal.getsignal(signal.SIGTERM)
    try:
        assert cli.main(["config", "dump"]) == 0  # called from Python: the caller lives on
        assert frozen == [] and thresholds == []
        monkeypatch.setattr("sys.argv", ["gradedge", "config", "dump"])
        assert cli.main() == 0
        assert frozen == [True] and thresholds == [cli.GC_THRESHOLDS] and "[experiment]" in capsys.readouterr().out
        assert signal.getsignal(signal.SIGTERM) is cli._on_sigterm
        monkeypatch.setattr("sys.argv", ["gradedge", "--no-such-flag"])
        with pytest.raises(SystemExit):
            cli.main()
        assert frozen == [True, True]
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if sigterm is None else sigterm)


def test_a_named_detector_takes_the_gate_set_for_it(tmp_path, fr079):
    """``--detector X --set detector.gate=Y`` runs X at gate Y (the flag used to replace
    the whole detector table after the sets, so a sweep of the gate was flat)."""
    import tomllib

    for source in (["--scene", "small", "--no-figures"], ["--log", str(fr079), "--max-windows", "1", "--no-figures"]):
        out = tmp_path / source[0].strip("-")
        assert cli.main(["-q", "repeatability", *source, "--detector", "planar", "--set", "detector.gate=3",
                         "--set", "experiment.chance_draws=5", "--out", str(out)]) == 0
        cfg = tomllib.loads((out / "latest" / "config.toml").read_text())
        table = cfg["detector"] if "detector" in cfg else cfg["experiment"]["detector"]
        assert table["name"] == "planar" and table["gate"] == 3.0, table
        assert json.loads((out / "latest" / "metrics.json").read_text())["detector_config"]["gate"] == 3.0
    out = tmp_path / "default"
    assert cli.main(["-q", "repeatability", "--scene", "small", "--no-figures", "--detector", "planar",
                     "--set", "experiment.chance_draws=5", "--out", str(out)]) == 0
    assert json.loads((out / "latest" / "metrics.json").read_text())["detector_config"]["gate"] == 9.0  # planar's own


def test_the_papers_18_is_quoted_only_for_the_papers_scene(tmp_path, capsys):
    common = ["--no-figures", "--set", "experiment.chance_draws=5", "--out", str(tmp_path)]
    assert cli.main(["repeatability", "--scene", "small", *common]) == 0
    assert "the paper" not in capsys.readouterr().out
    assert cli.main(["repeatability", "--scene", "paper_outdoor", *common]) == 0
    assert "found from all 5 poses within 1 m, free edges included (the paper: 18)" in capsys.readouterr().out


def test_scan_echoes_the_pose_in_the_units_it_was_given(tmp_path, capsys):
    out = tmp_path / "s.npz"
    assert cli.main(["scan", "--scene", "small", "--pose-deg", "3,4,90", "--out", str(out)]) == 0
    assert "from pose (3 m, 4 m, 90 deg) of small" in capsys.readouterr().out


def test_scene_descriptions_say_how_many_poses_they_have():
    import re

    import gradedge.scenes as scenes

    words = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6}
    for name in scenes.available():
        scene = scenes.load(name)
        said = re.findall(r"\b(one|two|three|four|five|six|\d+) (?:vehicle )?poses?\b", scene.description)
        for n in said:
            assert words.get(n, n if not n.isdigit() else int(n)) == len(scene.poses), (name, scene.description)


def test_detect_runs_the_detector_a_set_names(tmp_path, capsys):
    # `detect SCAN --set detector.name=X` once ran the gradient filter with X's settings, labelled X
    path = tmp_path / "s.npz"
    assert _run_cli(["scan", "--scene", "small", "--out", str(path)], capsys)[0] == 0
    by_flag, by_set = tmp_path / "flag", tmp_path / "set"
    assert _run_cli(["detect", str(path), "--detector", "planar", "--out", str(by_flag)], capsys)[0] == 0
    assert _run_cli(["detect", str(path), "--set", "detector.name=planar", "--out", str(by_set)], capsys)[0] == 0
    (a,), (b,) = by_flag.glob("*_detect_s_planar"), by_set.glob("*_detect_s_planar")
    assert (a / "events.csv").read_bytes() == (b / "events.csv").read_bytes()
    import gradedge as ge
    from gradedge.experiments.sources.scanfile import load_scan

    n = sum(1 for line in (a / "events.csv").read_text().splitlines()[1:] if ",gap," not in line and ",resume," not in line)
    assert n == ge.detect_scan(load_scan(path), "planar").indices.size > 0


def test_scan_of_a_scene_pose_is_the_scan_a_run_makes_there(tmp_path, capsys):
    # a run draws one noise stream per pose ([seed, pose]); scan --pose i draws the same
    import numpy as np

    import gradedge.scenes as scenes
    from gradedge.experiments.sources.frames import SceneSource
    from gradedge.experiments.sources.scanfile import load_scan

    frames = [f for w in SceneSource(scenes.load("small"), seed=3).windows() for f in w.frames]
    for i in (0, 1):
        path = tmp_path / f"s{i}.npz"
        code, _, err = _run_cli(["scan", "--scene", "small", "--pose", str(i), "--seed", "3", "--out", str(path)],
                                capsys)
        assert code == 0, err
        np.testing.assert_array_equal(load_scan(path).ranges, frames[i].rings[0].ranges)
