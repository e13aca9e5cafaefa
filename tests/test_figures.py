"""``gradedge figures``: every figure written, captions naming scene and settings, determinism."""

import argparse
import json
import math
import struct
import subprocess
import sys

import numpy as np
import pytest

from experiments import figures

EXPECTED = [f"fig{f.number:02d}_{f.name}" for f in figures.FIGURES]


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("figs")
    steps = []
    paths = figures.make_figures(out, seed=0, progress=steps.append)
    return out, paths, steps


def test_import_is_cheap():
    code = ("import sys, experiments.figures; "
            "print(any(m in sys.modules for m in ('matplotlib', 'pybullet', 'sim', 'trimesh')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_every_figure_written(made):
    out, paths, steps = made
    assert [f.number for f in figures.FIGURES] == list(range(3, 11))
    assert sum(steps) == 2 * len(figures.FIGURES)
    for stem in EXPECTED:
        png = out / f"{stem}.png"
        assert png in paths and (out / f"{stem}.npz") in paths
        w, h = _png_size(png)
        assert w >= 600 and h >= 400
        assert png.stat().st_size > 20_000  # a drawn figure, not a blank canvas
    assert paths[-2:] == [out / "captions.md", out / "captions.json"]
    assert all(p.exists() for p in paths)


def test_captions_name_scene_and_settings(made):
    out, _, _ = made
    caps = json.loads((out / "captions.json").read_text(encoding="utf-8"))
    assert caps["seed"] == 0
    by_num = {c["figure"]: c for c in caps["figures"]}
    assert sorted(by_num) == list(range(3, 11))
    scenes_ = {3: "wall", 4: "wall", 5: "cliff", 7: "built_up", 8: "built_up", 9: "cliff", 10: "trees"}
    md = (out / "captions.md").read_text(encoding="utf-8")
    for num, scene in scenes_.items():
        c = by_num[num]
        assert c["scene"] == scene and c["pose"] is not None and c["seed"] == 0
        assert set(c["ladar"]) >= {"angle_increment", "noise", "beam_divergence", "range_max"}
        assert f"## Fig. {num}" in md and f"scene '{scene}'" in md
    # Fig. 3 is the noise-free line of sight, Fig. 4 the AMCW default
    assert by_num[3]["ladar"]["noise"]["model"] == "ideal" and by_num[3]["ladar"]["beam_divergence"] == 0.0
    assert by_num[3]["rng"] is None
    assert by_num[4]["ladar"]["noise"]["model"] == "amcw" and by_num[4]["ladar"]["beam_divergence"] > 0
    assert by_num[4]["rng"] == "numpy.random.default_rng([0, 4])"
    for num in (7, 8, 9, 10):
        d = by_num[num]["detector"]
        assert d["detector"] == "gradient" and d["gate"] > 0 and "update" in d
    assert by_num[7]["ladar"]["angle_min"] == 0.0 and by_num[8]["window_rad"] == [4.1, 6.1]
    assert by_num[6]["scene"] is None and "d_minus_eq2" in by_num[6]


def test_figure_data_is_consistent(made):
    out, _, _ = made
    # Fig. 3: Δ on a noise-free plane is zero to rounding
    d3 = np.load(out / "fig03_wall_line_of_sight.npz")
    assert np.nanmax(np.abs(d3["delta"])) < 1e-9 and np.isfinite(d3["delta"]).sum() > 100
    # Fig. 4's noisy Δ is not; its reference is Fig. 3's data
    d4 = np.load(out / "fig04_wall_noisy.npz")
    assert np.nanstd(d4["delta"]) > 1e-3
    np.testing.assert_array_equal(d4["reference_range"], d3["range"])
    # Fig. 6: Eqs. 2-3 and the drawn intersections agree
    d6 = np.load(out / "fig06_bounds_construction.npz")
    np.testing.assert_allclose(d6["bounds_eq"], d6["bounds_intersection"], rtol=1e-12)
    # Fig. 8 is a window of Fig. 7's scan; features lie outside the applied gate
    d7, d8 = np.load(out / "fig07_built_up_sweep.npz"), np.load(out / "fig08_built_up_zoom.npz")
    np.testing.assert_array_equal(d7["range"], d8["range"])
    f = d7["features"]
    assert f.size > 0
    r = d7["range"][f]
    assert np.all((r < d7["lower"][f]) | (r > d7["upper"][f]))
    assert d7["bearing"][0] == 0.0 and d7["bearing"][-1] < 2 * math.pi


def test_gradient_trace_matches_geometry():
    from gradedge import Scan
    from gradedge.geometry import gradient_change

    r = np.array([5.0, 5.2, np.inf, 5.1, 5.3, 5.0, 4.9])
    s = Scan(r, np.full(r.size, 1e-4), angle_min=0.0, angle_increment=0.01, range_min=0.1, range_max=50.0)
    d = figures.gradient_trace(s)
    assert np.isnan(d[[0, 1, 2, 3, 6]]).all()
    assert d[4] == pytest.approx(float(gradient_change(5.1, 5.3, 5.0, 0.01)))
    assert d[5] == pytest.approx(float(gradient_change(5.3, 5.0, 4.9, 0.01)))


def test_data_deterministic():
    a = figures.figure_data(seed=3)
    b = figures.figure_data(seed=3)
    for fa, fb in zip(a, b):
        assert fa.caption == fb.caption
        assert fa.arrays.keys() == fb.arrays.keys()
        for k in fa.arrays:
            np.testing.assert_array_equal(fa.arrays[k], fb.arrays[k])
    c = figures.figure_data(seed=4)
    noisy = [i for i, f in enumerate(a) if f.caption.get("rng")]
    assert any(not np.array_equal(a[i].arrays["range"], c[i].arrays["range"], equal_nan=True) for i in noisy)


def test_cli(tmp_path, capsys):
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers()
    figures.add_parser(sub)
    args = ap.parse_args(["figures", "--out", str(tmp_path), "--seed", "1", "--quiet"])
    assert args.func is figures.cmd_figures
    assert args.func(args) == 0
    runs = [p for p in tmp_path.iterdir() if p.name.endswith("_figures")]
    assert len(runs) == 1
    assert all((runs[0] / f"{s}.png").exists() for s in EXPECTED)
    assert json.loads((runs[0] / "captions.json").read_text())["seed"] == 1
    assert (tmp_path / "latest").resolve() == runs[0].resolve()
    assert str(runs[0]) in capsys.readouterr().out


def test_cli_figures_set_reaches_the_detector(tmp_path, capsys):
    import tomllib

    from experiments import cli

    code = cli.main(["figures", "--set", "detector.gate=16", "--quiet", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    run = tmp_path / "latest"
    assert tomllib.loads((run / "config.toml").read_text())["detector"]["gate"] == 16.0
    assert "gate D > 16" in (run / "captions.md").read_text()
    code = cli.main(["figures", "--set", "ladar.sub_rays=2", "--quiet", "--out", str(tmp_path)])
    assert code == 2 and "only [detector] keys" in capsys.readouterr().err
