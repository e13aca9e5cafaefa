"""gradedge report: saved runs side by side, their paired differences, one self-contained page."""

from __future__ import annotations

import json
import re

import pytest

from gradedge.experiments import cli
from gradedge.experiments.tools.report import comparison, load_run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    argv = {"gradient": ["--scene", "built_up"], "planar": ["--scene", "built_up", "--detector", "planar"],
            "small": ["--scene", "small"]}
    for name, extra in argv.items():
        assert cli.main(["-q", "repeatability", *extra, "--out", str(out / name)]) == 0
    return {name: out / name / "latest" for name in argv}


def test_runs_of_the_same_windows_get_a_paired_difference(runs):
    a, b, c = (load_run(runs[k]) for k in ("gradient", "planar", "small"))
    pairs = {(p["a"], p["b"]): p for p in comparison([a, b, c])}
    same = pairs[(a.name, b.name)]
    assert same["same_windows"] and same["p_value"] is not None and same["significant"] is not None
    ka = a.metrics["repeatability"]["headline"]["kappa"]
    kb = b.metrics["repeatability"]["headline"]["kappa"]
    assert same["kappa_diff"] == pytest.approx(ka - kb, abs=1e-12)  # the point estimate: the headlines' difference
    assert same["ci95_low"] <= same["kappa_diff"] <= same["ci95_high"]
    other = pairs[(a.name, c.name)]  # another scene: other windows, intervals only
    assert not other["same_windows"] and other["p_value"] is None


def test_the_cli_writes_a_self_contained_page_and_prints_the_tables(runs, tmp_path, capsys):
    code = cli.main(["report", str(runs["gradient"]), str(runs["planar"]), "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "| built_up | gradient |" in out and "| built_up | planar |" in out
    assert "paired over the same windows" in out
    page = (tmp_path / "latest" / "report.html").read_text(encoding="utf-8")
    srcs = re.findall(r'src="([^"]+)"', page)
    assert srcs and all(s.startswith("data:image/") for s in srcs)  # every figure embedded
    assert not re.search(r"(href|src)=\"(https?:|/|\.\.)", page) and "<script" not in page  # no server, no fetch
    assert page.count("<figure>") >= 4  # the runs' own figures (the default run draws four)
    assert "[detector]" in page and "provenance" in page
    assert (tmp_path / "latest" / "report.md").read_text(encoding="utf-8").startswith("# gradedge report")
    assert json.loads((tmp_path / "latest" / "run.json").read_text())["complete"] is True


def test_an_incomplete_run_is_one_error_line(tmp_path, capsys):
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "metrics.json").write_text("{}", encoding="utf-8")
    code = cli.main(["report", str(tmp_path / "half"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "half" in err


@pytest.mark.parametrize("metrics, words", [
    ("[1, 2]", "not a metrics.json (a JSON object of metrics expected, got list)"),
    ('{"source": 5, "detector": [1]}', "not a metrics.json of a run: detector is list"),
    ('{"repeatability": {"headline": {"kappa": "x"}}}', "repeatability.headline.kappa is str"),
    ('{"repeatability": {"headline": {"kappa": 0.5, "kappa_ci95": [0.1]}}}', "kappa_ci95 is not two numbers"),
    # numbers no run writes (they once printed as given: a rate of 1.70, -3 windows, nan)
    ('{"repeatability": {"headline": {"rate": 1.7}}}', "repeatability.headline.rate is 1.7 (a finite number from 0"),
    ('{"repeatability": {"windows": -3}}', "repeatability.windows is -3 (a finite number from 0 to inf"),
    ('{"repeatability": {"headline": {"kappa": NaN}}}', "repeatability.headline.kappa is nan (a finite number"),
    ('{"repeatability": {"headline": {"kappa": 1.5}}}', "repeatability.headline.kappa is 1.5"),
    ('{"truth": {"own": {"precision": -0.1}}}', "truth.own.precision is -0.1"),
])
def test_a_metrics_json_of_the_wrong_shape_is_one_line_naming_the_file(tmp_path, capsys, metrics, words):
    # it was an internal error (AttributeError, TypeError) deep in the table
    from gradedge.experiments import cli

    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text('{"complete": true}', encoding="utf-8")
    (run / "metrics.json").write_text(metrics, encoding="utf-8")
    assert cli.main(["report", str(run), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gradedge: error: {run / 'metrics.json'}: ") and words in err and err.count("\n") == 1, err


def test_a_run_without_the_headline_cell_is_read():
    # a table without the headline cell writes headline null, which the shape check once refused
    from gradedge.experiments.tools.report import check_metrics

    check_metrics({"repeatability": {"headline": None, "windows": 2}}, "m.json")


def test_the_same_run_twice_is_refused_not_compared_with_itself(tmp_path, capsys):
    from gradedge.experiments import cli

    assert cli.main(["-q", "repeatability", "--scene", "small", "--no-figures", "--out", str(tmp_path / "r")]) == 0
    run = tmp_path / "r" / "latest"
    code = cli.main(["report", str(run), str(run / "metrics.json"), "--out", str(tmp_path / "rep")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "the same run as" in err and "give each run once" in err, err
    assert not (tmp_path / "rep").exists()


def test_a_pair_over_fewer_windows_than_the_runs_says_how_many(runs):
    # a window where either run found nothing has no rate: the paired difference is over
    # the others, and the table says so instead of "the same windows"
    from gradedge.experiments.tools.report import report_text

    a, b = (load_run(runs[k]) for k in ("gradient", "planar"))
    pair = comparison([a, b])[0]
    assert pair["windows"] == pair["windows_paired"] >= 2  # both scored every window here
    assert "paired over the same windows" in report_text([a, b], [pair])
    fewer = dict(pair, windows_paired=pair["windows"] - 1)
    text = report_text([a, b], [fewer])
    assert f"paired over the {pair['windows'] - 1} of {pair['windows']} windows both scored" in text
    assert "paired over the same windows" not in text


def test_runs_scored_by_another_protocol_version_are_not_paired(runs, tmp_path):
    import shutil

    a = load_run(runs["gradient"])
    older = tmp_path / "older"
    shutil.copytree(runs["planar"].resolve(), older)
    m = json.loads((older / "metrics.json").read_text())
    m["repeatability"]["protocol_version"] -= 1  # as a run of before the last protocol change
    (older / "metrics.json").write_text(json.dumps(m))
    assert comparison([a, load_run(runs["planar"])])[0]["same_windows"]
    pair = comparison([a, load_run(older)])[0]
    assert not pair["same_windows"] and pair["p_value"] is None
