"""``gradedge figures``: every figure written, captions naming scene and settings, determinism;
formats and dpi, captions out of the image, letters placed without collisions and unique
across figures, Figs. 11-12, ``--config``/``--set``/flags."""

import argparse
import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gradedge.experiments.cli import cmd_figures
from gradedge.experiments.viz import figure_render, figures, figures_run
from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN, FigureOptions

EXPECTED = [f"fig{f.number:02d}_{f.name}" for f in figures.FIGURES]


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", head[16:24])


def _png_phys(path):
    """(x, y) pixels per metre of a PNG's pHYs chunk, or None."""
    data = path.read_bytes()
    pos = 8
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        if kind == b"pHYs":
            x, y, unit = struct.unpack(">IIB", data[pos + 8:pos + 17])
            assert unit == 1  # metres
            return x, y
        pos += 12 + n
    return None


@pytest.fixture(scope="module")
def data():
    steps = []
    return figures.figure_data(seed=0, progress=steps.append), steps


@pytest.fixture(scope="module")
def made(tmp_path_factory, data):
    out = tmp_path_factory.mktemp("figs")
    fds, steps = data
    steps = list(steps)
    paths = figures_run.make_figures(out, progress=steps.append, data=fds)
    return out, paths, steps


@pytest.fixture
def few(monkeypatch):
    """Only Fig. 6 (no simulation) for the CLI tests."""
    keep = tuple(f for f in figures.FIGURES if f.number == 6)
    monkeypatch.setattr(figures, "FIGURES", keep)
    return [f"fig{f.number:02d}_{f.name}" for f in keep]


@pytest.fixture
def few9(monkeypatch):
    """Only Fig. 9 (one cliff scan, the detector's) for the CLI tests."""
    keep = tuple(f for f in figures.FIGURES if f.number == 9)
    monkeypatch.setattr(figures, "FIGURES", keep)
    return [f"fig{f.number:02d}_{f.name}" for f in keep]


def test_import_is_cheap():
    code = ("import sys, gradedge.experiments.viz.figures; "
            "print(any(m in sys.modules for m in ('matplotlib', 'pybullet', 'gradedge.sim', 'trimesh')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_every_figure_written(made):
    out, paths, steps = made
    assert [f.number for f in figures.FIGURES] == list(range(3, 13))
    assert sum(steps) == 2 * len(figures.FIGURES)
    for stem in EXPECTED:
        png = out / f"{stem}.png"
        assert png in paths and (out / f"{stem}.npz") in paths
        w, h = _png_size(png)
        assert w >= 600 and h >= 400
        # drawn at the printed size: no wider than the text (fig. 11's legend once took it to 6.59 in)
        assert w <= TEXT_WIDTH_IN * FigureOptions().dpi + 1, (stem, w)
        assert png.stat().st_size > 20_000  # a drawn figure, not a blank canvas
    assert paths[-2:] == [out / "captions.md", out / "captions.json"]
    assert all(p.exists() for p in paths)


def test_captions_name_scene_and_settings(made):
    out, _, _ = made
    caps = json.loads((out / "captions.json").read_text(encoding="utf-8"))
    assert caps["seed"] == 0
    by_num = {c["figure"]: c for c in caps["figures"]}
    assert sorted(by_num) == list(range(3, 13))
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


def test_data_deterministic(data):
    a, _ = data
    b = figures.figure_data(seed=0)
    for fa, fb in zip(a, b):
        assert fa.caption == fb.caption
        assert fa.arrays.keys() == fb.arrays.keys()
        for k in fa.arrays:
            np.testing.assert_array_equal(fa.arrays[k], fb.arrays[k])
    c = figures.figure_data(seed=4)
    noisy = [i for i, f in enumerate(a) if f.caption.get("rng")]
    assert any(not np.array_equal(a[i].arrays["range"], c[i].arrays["range"], equal_nan=True) for i in noisy
               if "range" in a[i].arrays)
    assert not np.array_equal(a[-1].arrays["features_xy"], c[-1].arrays["features_xy"])  # Figs. 11-12 too


def test_cli(tmp_path, capsys, few):
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers()
    cmd_figures.add_parser(sub)
    args = ap.parse_args(["figures", "--out", str(tmp_path), "--seed", "1", "--quiet"])
    assert args.func is cmd_figures.cmd_figures
    assert args.func(args) == 0
    runs = [p for p in tmp_path.iterdir() if p.name.endswith("_figures")]
    assert len(runs) == 1
    assert all((runs[0] / f"{s}.png").exists() for s in few)
    assert json.loads((runs[0] / "captions.json").read_text())["seed"] == 1
    assert (tmp_path / "latest").resolve() == runs[0].resolve()
    assert str(runs[0]) in capsys.readouterr().out


def test_cli_figures_set_reaches_the_detector(tmp_path, capsys, few9):
    import tomllib

    from gradedge.experiments import cli

    code = cli.main(["figures", "--set", "detector.gate=16", "--quiet", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    run = tmp_path / "latest"
    assert tomllib.loads((run / "config.toml").read_text())["detector"]["gate"] == 16.0
    assert "gate D > 16" in (run / "captions.md").read_text()
    code = cli.main(["figures", "--set", "ladar.sub_rays=2", "--quiet", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "[ladar]: unknown table; expected one of detector, figures" in err and err.count("\n") == 1


# --------------------------------------------------------------------------- formats and dpi
def _by_number(fds, *numbers):
    return [fd for fd in fds if fd.spec.number in numbers]


def test_formats_magic_and_dpi(tmp_path, data):
    from gradedge.experiments.viz.figure_output import FigureOptions

    fds, _ = data
    one = _by_number(fds, 6)
    sizes = {}
    for fmt, dpi in (("png", 300), ("png", 150), ("pdf", 300), ("svg", 300)):
        out = tmp_path / f"{fmt}{dpi}"
        paths = figures_run.make_figures(out, data=one, options=FigureOptions(format=fmt, dpi=dpi))
        assert paths[0].name == f"{one[0].stem}.{fmt}"
        head = paths[0].read_bytes()[:200]
        if fmt == "png":
            assert head[:8] == b"\x89PNG\r\n\x1a\n"
            ppm = round(dpi / 0.0254)
            assert _png_phys(paths[0]) == (ppm, ppm)
            sizes[dpi] = _png_size(paths[0])
        elif fmt == "pdf":
            assert head.startswith(b"%PDF-")
        else:
            assert head.startswith(b"<?xml") and b"<svg" in head
        caps = json.loads((out / "captions.json").read_text())
        assert caps["figures"][0]["file"] == paths[0].name
        assert f"`{paths[0].name}`" in (out / "captions.md").read_text(encoding="utf-8")
    # the same figure at half the dpi: half the pixels each way (to the crop's rounding)
    (w3, h3), (w1, h1) = sizes[300], sizes[150]
    assert abs(w3 - 2 * w1) <= 4 and abs(h3 - 2 * h1) <= 4


@pytest.mark.parametrize("fmt", ["png", "pdf", "svg"])
def test_figure_bytes_deterministic(tmp_path, data, fmt):
    from gradedge.experiments.viz.figure_output import FigureOptions

    fd = _by_number(data[0], 9)  # lettered, leader lines, a legend
    a = figures_run.make_figures(tmp_path / "a", data=fd, options=FigureOptions(format=fmt, dpi=100))[0]
    b = figures_run.make_figures(tmp_path / "b", data=fd, options=FigureOptions(format=fmt, dpi=100))[0]
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("kwargs, needle", [
    ({"format": "gif"}, "expected one of png, pdf, svg, got 'gif'"),
    ({"dpi": 10}, "expected 50 to 1200, got 10"),
    ({"dpi": 5000}, "expected 50 to 1200, got 5000"),
    ({"dpi": "high"}, "whole number of dots per inch, got 'high'"),
    ({"dpi": 72.5}, "whole number of dots per inch, got 72.5"),
    ({"dpi": True}, "whole number of dots per inch"),
    ({"caption_in_figure": "yes"}, "expected true or false"),
])
def test_bad_figure_options(kwargs, needle):
    from gradedge.experiments.viz.figure_output import FigureError, FigureOptions
    from gradedge.errors import GradedgeError

    with pytest.raises(FigureError, match=re.escape(needle)) as info:
        FigureOptions(**kwargs)
    assert isinstance(info.value, GradedgeError)


# --------------------------------------------------------------------------- captions out of the image
def _all_texts(fig):
    texts = list(fig.texts)
    if getattr(fig, "_suptitle", None) is not None:
        texts.append(fig._suptitle)
    for ax in fig.axes:
        texts += list(ax.texts) + [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label]
        if ax.get_legend() is not None:
            texts += ax.get_legend().get_texts()
    return [t.get_text() for t in texts if t.get_text()]


def test_no_caption_in_the_image_by_default(letters_drawn, data):
    from gradedge.experiments.viz.figure_output import FigureOptions, paper_style

    fds = {fd.spec.number: fd for fd in data[0]}
    for n, fd in fds.items():  # every figure as `gradedge figures` draws it
        plain = letters_drawn[n]["texts"]
        cap = fd.spec.paper_caption
        assert plain, n  # the axes labels are there
        assert not any(cap[:40] in t or "Fig." in t or "Simulated:" in t for t in plain), (n, plain)
    for n in (6, 9, 12):  # the positive control: the option does put it there
        with paper_style():
            captioned = _all_texts(figure_render.render(fds[n], FigureOptions(caption_in_figure=True)))
        cap = fds[n].spec.paper_caption
        assert any(f"Fig. {n} (paper)" in t and cap[:40] in t.replace("\n", " ") for t in captioned)


def test_captions_md(made):
    import subprocess as sp

    from gradedge.experiments.results import provenance

    out, _, _ = made
    md = (out / "captions.md").read_text(encoding="utf-8")
    for f in figures.FIGURES:
        stem = f"fig{f.number:02d}_{f.name}"
        i = md.index(f"## Fig. {f.number} — `{stem}.png`")
        section = md[i:md.find("\n## ", i + 1)]
        assert f"Fig. {f.number} (paper): {f.paper_caption}" in section
        assert '"seed": 0' in section
    assert "seed 0" in md and "[figures]" in md and "[detector]" in md and 'format = "png"' in md
    git = provenance()["git"]
    if git is not None:  # run from a checkout: the commit the figures were made at
        root = Path(figures.__file__).resolve().parents[1]
        head = sp.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
        assert git["commit"] == head and f"git commit {head}" in md
    else:
        assert "git commit unknown" in md
    caps = json.loads((out / "captions.json").read_text(encoding="utf-8"))
    assert caps["config"]["figures"] == {"seed": 0, "format": "png", "dpi": 300, "caption_in_figure": False}
    assert set(caps["provenance"]) == {"gradedge_version", "kernel", "git"}


# --------------------------------------------------------------------------- letters
def _labels_and_markers(fig):
    """Per axes: [(letter, text box, anchor display xy)], [(marker box, display xy)], axes box."""
    from matplotlib.text import Text

    from gradedge.experiments.viz.labels import LETTER_GID

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    out = []
    for ax in fig.axes:
        labels = []
        for t in ax.texts:
            gid = str(t.get_gid() or "")
            if gid.startswith(LETTER_GID):
                box = Text.get_window_extent(t, renderer)
                labels.append((gid[len(LETTER_GID):], box, ax.transData.transform(t.xy)))
        markers = []
        half = fig.dpi / 72.0 / 2
        for line in ax.get_lines():
            if str(line.get_gid() or "").startswith("markers:"):
                xy = line.get_xydata()
                xy = xy[np.all(np.isfinite(xy), axis=1)]
                for p in ax.transData.transform(xy) if len(xy) else []:
                    h = half * line.get_markersize()
                    markers.append(((p[0] - h, p[1] - h, p[0] + h, p[1] + h), p))
        out.append((labels, markers, ax.get_window_extent(renderer)))
    return out


def _overlap(a, b):
    ax0, ay0, ax1, ay1 = a
    bx0, by0, bx1, by1 = b
    return min(ax1, bx1) - max(ax0, bx0) > 0 and min(ay1, by1) - max(ay0, by0) > 0


def _check_labels(fig, number):
    """Assert no label leaves its axes, overlaps another or covers a marker other than its own;
    returns [(letter, anchor display xy)]."""
    got = []
    for labels, markers, frame in _labels_and_markers(fig):
        boxes = [(s, tuple(b.extents), a) for s, b, a in labels]
        for i, (s, b, a) in enumerate(boxes):
            assert frame.x0 <= b[0] and b[2] <= frame.x1 and frame.y0 <= b[1] and b[3] <= frame.y1, \
                (number, s, "outside the axes")
            for s2, b2, _ in boxes[i + 1:]:
                assert not _overlap(b, b2), (number, s, s2)
            for mbox, mxy in markers:
                if np.hypot(*(mxy - a)) < 1e-6:
                    continue  # its own marker
                assert not _overlap(b, mbox), (number, s, "covers a marker at", mxy)
        got += [(s, a) for s, _, a in boxes]
    return got


@pytest.fixture(scope="module")
def letters_drawn(data):
    """{figure number: {"letters": [...], "texts": every text drawn}}, after checking every figure's
    labels for collisions (one drawing of each figure serves all the tests that read it)."""
    from gradedge.experiments.viz.figure_output import paper_style

    drawn = {}
    for fd in data[0]:
        with paper_style():
            fig = figure_render.render(fd)
            texts = _all_texts(fig)
            got = _check_labels(fig, fd.spec.number)
        drawn[fd.spec.number] = {"letters": [s for s, _ in got], "texts": texts}
    return drawn


def test_labels_do_not_collide(letters_drawn, data):
    # the collision checks run in the fixture; here: every lettered figure has its letters
    letters_drawn = {n: v["letters"] for n, v in letters_drawn.items()}
    fds = {fd.spec.number: fd for fd in data[0]}
    assert sorted(n for n, v in letters_drawn.items() if v) == [6, 8, 9, 10, 11, 12]
    for n in (8, 9, 10):
        assert letters_drawn[n] == fds[n].caption["letters"]
        assert len(letters_drawn[n]) == fds[n].caption["features_shown"] > 0
    assert letters_drawn[6] == list("ABEFG")


def test_labels_do_not_collide_at_the_saved_dpi(data):
    # placed at the canvas's 100 dpi, saved at 300: offsets are in points, so the placement holds
    from gradedge.experiments.viz.figure_output import paper_style

    for fd in _by_number(data[0], 8, 10):
        with paper_style():
            fig = figure_render.render(fd)
            fig.set_dpi(300)
            assert len(_check_labels(fig, fd.spec.number)) == fd.caption["features_shown"]


def test_letters_unique_across_figures(letters_drawn, data):
    letters_drawn = {n: v["letters"] for n, v in letters_drawn.items()}
    points = {n: set(letters_drawn[n]) for n in (6, 8, 9, 10)}
    for a in points:
        assert len(points[a]) == len(letters_drawn[a])  # none twice in a figure
        for b in points:
            if a < b:
                assert not points[a] & points[b], (a, b, points[a] & points[b])
    # Figs. 11 and 12 letter the same objects with the same letters, the paper's A-D
    fds = {fd.spec.number: fd for fd in data[0]}
    assert letters_drawn[11] == letters_drawn[12] == ["A", "B", "C", "D"]
    assert fds[11].caption["objects"] == fds[12].caption["objects"]
    # feature letters are never an object's letter either
    assert not (points[8] | points[9] | points[10]) & set(letters_drawn[11])


def test_point_letters_blocks():
    assert figures.point_letters(9, 4) == ["P", "Q", "R", "P\u2032"]
    assert figures.point_letters(8, 13) == list("HJKLMN") + [c + "\u2032" for c in "HJKLMN"] + ["H\u2033"]
    blocks = list(figures.POINT_LETTERS.values())
    assert len(set("".join(blocks))) == sum(map(len, blocks))  # disjoint
    assert not set("".join(blocks)) & set("IO")  # the paper skips I and O


def test_label_placer_separates_crowded_points():
    from gradedge.experiments.viz.labels import marker_boxes, overlap, place_labels, text_box
    from gradedge.experiments.viz.plots import new_figure

    fig, ax = new_figure(figsize=(3, 3))
    xy = np.array([[0.5, 0.5], [0.505, 0.5], [0.5, 0.505], [0.51, 0.51], [0.2, 0.8]])
    ax.plot(*xy.T, "*", ls="none", ms=8, gid="markers:test")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    placed = place_labels(ax, xy, list("PQRST"))
    renderer = fig.canvas.get_renderer()
    boxes = [text_box(p.text, renderer) for p in placed]
    marks = marker_boxes(ax, xy, 8.0)
    for i, b in enumerate(boxes):
        assert all(not overlap(b, c) for c in boxes[i + 1:])
        assert all(not overlap(b, m) for m in marks)
    assert all(p.overlaps == 0 for p in placed)
    # the four stacked points get leader lines; the lone one is beside its marker without one
    assert [p.leader for p in placed] == [True, True, True, True, False]
    # deterministic
    fig2, ax2 = new_figure(figsize=(3, 3))
    ax2.plot(*xy.T, "*", ls="none", ms=8, gid="markers:test")
    ax2.set_xlim(0, 1)
    ax2.set_ylim(0, 1)
    assert [p.offset for p in place_labels(ax2, xy, list("PQRST"))] == [p.offset for p in placed]


# --------------------------------------------------------------------------- Figs. 11-12
def test_figs_11_12(made):
    out, _, _ = made
    caps = {c["figure"]: c for c in json.loads((out / "captions.json").read_text())["figures"]}
    for n in (11, 12):
        c = caps[n]
        assert c["scene"] == "paper_outdoor"
        assert {k: (v["object"], v["kind"]) for k, v in c["objects"].items()} == {
            "A": ("A", "tree_cluster"), "B": ("B", "rock_face"), "C": ("C", "enclosure"), "D": ("D", "brick_wall")}
    assert caps[11]["pose"] == [23.0, 15.0, 0.0]  # the paper's (23, 15)
    d11 = np.load(out / "fig11_outdoor_plan.npz")
    assert len(d11["features_xy"]) == caps[11]["features_shown"] > 10
    d12 = np.load(out / "fig12_outdoor_repeatability.npz")
    assert caps[12]["groups_all_poses"] == int(np.sum(d12["group_sizes"] == 5)) > 0
    assert caps[12]["groups_two_to_n_minus_one"] == int(np.sum((d12["group_sizes"] >= 2) & (d12["group_sizes"] < 5)))
    assert sorted(set(d12["features_pose"].tolist())) == [0, 1, 2, 3, 4]
    md = (out / "captions.md").read_text(encoding="utf-8")
    assert md.count("Object letters: Section 5 names the objects") == 2


# --------------------------------------------------------------------------- --config, --set, flags
def test_cli_config_round_trip_and_flags(tmp_path, capsys, few):
    import tomllib

    from gradedge.experiments import cli

    a = tmp_path / "a"
    code = cli.main(["figures", "--set", "figures.dpi=120", "--set", "detector.gate=12", "--format", "svg",
                     "--seed", "2", "--quiet", "--out", str(a)])
    assert code == 0, capsys.readouterr().err
    first = (a / "latest" / "config.toml").read_text()
    cfg = tomllib.loads(first)
    assert cfg["figures"] == {"seed": 2, "format": "svg", "dpi": 120, "caption_in_figure": False}
    assert cfg["detector"]["gate"] == 12.0
    assert all((a / "latest" / f"{s}.svg").exists() for s in few)
    # the run's config.toml repeats it
    b = tmp_path / "b"
    assert cli.main(["figures", "--config", str(a / "latest" / "config.toml"), "--quiet", "--out", str(b)]) == 0
    assert (b / "latest" / "config.toml").read_text() == first
    for s in few:
        assert (b / "latest" / f"{s}.svg").read_bytes() == (a / "latest" / f"{s}.svg").read_bytes()
    # flags over --set over the file
    c = tmp_path / "c"
    assert cli.main(["figures", "--config", str(a / "latest" / "config.toml"), "--set", "figures.dpi=200",
                     "--dpi", "100", "--format", "png", "--caption-in-figure", "--quiet", "--out", str(c)]) == 0
    cfg = tomllib.loads((c / "latest" / "config.toml").read_text())
    assert cfg["figures"] == {"seed": 2, "format": "png", "dpi": 100, "caption_in_figure": True}
    png = c / "latest" / f"{few[0]}.png"
    assert _png_phys(png) == (round(100 / 0.0254),) * 2


@pytest.mark.parametrize("argv, needle", [
    (["--dpi", "20"], "figure dpi: expected 50 to 1200, got 20"),
    (["--dpi", "300dpi"], "figure dpi: expected a whole number of dots per inch, got '300dpi'"),
    (["--format", "jpg"], "figure format: expected one of png, pdf, svg, got 'jpg'"),
    (["--set", "figures.dpi=0"], "--set: [figures]: figure dpi: expected 50 to 1200, got 0"),
    (["--set", "figures.colour=1"], "--set: [figures]: colour: unknown key"),
    (["--seed", "-1"], "--seed: expected an integer >= 0, got -1"),  # named by the flag
])
def test_cli_bad_figure_input(tmp_path, capsys, argv, needle):
    from gradedge.experiments import cli

    code = cli.main(["figures", *argv, "--quiet", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("gradedge: error: ") and err.count("\n") == 1, err
    assert needle in err
    assert not any(tmp_path.iterdir())  # refused before any folder was made


def test_cli_bad_config_file(tmp_path, capsys):
    from gradedge.experiments import cli

    bad = tmp_path / "bad.toml"
    bad.write_text('[figures]\ndpi = "high"\n')
    code = cli.main(["figures", "--config", str(bad), "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and f"{bad}: [figures]: figure dpi: expected a whole number" in err
    bad.write_text('[ladar]\nsub_rays = 2\n')
    assert cli.main(["figures", "--config", str(bad), "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert f"{bad}: [ladar]: unknown table" in capsys.readouterr().err


def test_cli_repeatability_figure_format(tmp_path, capsys):
    from gradedge.experiments import cli

    code = cli.main(["repeatability", "--scene", "small", "--set", "experiment.chance_draws=3", "--format", "pdf",
                     "--dpi", "100", "--quiet", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    run = tmp_path / "latest"
    for stem in ("fig11_plan_view", "fig12_repeatability", "fig7_range_bearing"):
        assert (run / f"{stem}.pdf").read_bytes().startswith(b"%PDF-")
        assert not (run / f"{stem}.png").exists()
    code = cli.main(["repeatability", "--scene", "small", "--dpi", "9", "--quiet", "--out", str(tmp_path / "x")])
    assert code == 2 and "figure dpi: expected 50 to 1200, got 9" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_repeatability_figures_default_to_screen_resolution(tmp_path, capsys):
    # The run's own figures are diagnostics drawn on every default run: 150 dpi PNG
    # unless --dpi asks; the paper figures' default stays 300.
    from gradedge.experiments import cli
    from gradedge.experiments.viz.figure_output import DEFAULT_DPI, RUN_DPI

    assert (RUN_DPI, DEFAULT_DPI) == (150, 300)
    code = cli.main(["repeatability", "--scene", "small", "--set", "experiment.chance_draws=3", "--quiet",
                     "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    ppm = _png_phys(tmp_path / "latest" / "fig11_plan_view.png")
    assert ppm is not None and round(ppm[0] * 0.0254) == 150


def test_the_bounds_figures_name_each_line_once(data):
    """Figs. 7–10: one legend for both panels, every entry a different line (the zero line
    of the gate panel is the measured range, named once as the range panel's line)."""
    from matplotlib.colors import to_rgba

    from gradedge.experiments.viz.figure_output import FigureOptions, paper_style

    for fd in data[0]:
        if fd.spec.kind != "bounds":
            continue
        with paper_style():
            fig = figure_render.render(fd, FigureOptions())
        legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
        assert len(legends) == 1, fd.spec.number
        labels = [t.get_text() for t in legends[0].get_texts()]
        assert len(labels) == len(set(labels)) and not any("(0)" in lab for lab in labels), labels
        looks = []
        for h in legends[0].legend_handles:
            get = getattr(h, "get_color", None) or getattr(h, "get_facecolor", None)
            looks.append((str(to_rgba(get())) if get else "", getattr(h, "get_linestyle", lambda: "")(),
                          getattr(h, "get_marker", lambda: "")()))
        assert len(looks) == len(set(looks)), (fd.spec.number, labels, looks)

