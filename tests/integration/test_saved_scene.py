"""A saved config pins its scene (issue 25, case 7): the scene file's resolved path, so
that ``--config <run>/config.toml`` runs the same scene from any folder, and its SHA-256,
so that a scene whose content changed since is refused with one line (the config's
side: ``tests/unit/experiments/test_scene_pin.py``)."""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

import gradedge.scenes as scenes
from gradedge.experiments import cli

SMALL = scenes.scene_path("small")
RUN = ["repeatability", "--no-figures", "--quiet", "--set", "experiment.chance_draws=5"]


def _scene_in(folder: Path, extra_post_x: float | None = None) -> Path:
    """``folder/sc/ok.toml``: the ``small`` scene, with a second post at ``extra_post_x`` (m) if given."""
    (folder / "sc").mkdir(parents=True)
    path = folder / "sc" / "ok.toml"
    text = SMALL.read_text(encoding="utf-8")
    path.write_text(text if extra_post_x is None else _moved_post(text, extra_post_x), encoding="utf-8")
    return path


def _moved_post(text: str, x: float) -> str:
    """``text`` with another post at ``x`` (m): another scene of the same name."""
    return text + f'\n[[objects]]\nname = "extra"\nkind = "post"\npose = {{ x = {x!r}, y = 4.0 }}\n'


def _run(capsys, *argv) -> tuple[int, str]:
    code = cli.main([*RUN, *argv])
    return code, capsys.readouterr().err


def test_a_saved_config_runs_its_own_scene_from_another_folder(tmp_path, monkeypatch, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    scene_a = _scene_in(a)
    _scene_in(b, extra_post_x=-2.0)  # a same-named ../sc/ok.toml that is another scene
    (a / "work").mkdir()
    (b / "work").mkdir()
    monkeypatch.chdir(a / "work")
    code, err = _run(capsys, "--scene", "../sc/ok.toml", "--out", str(tmp_path / "first"))
    assert code == 0, err
    saved = tmp_path / "first" / "latest"
    experiment = tomllib.loads((saved / "config.toml").read_text())["experiment"]
    assert experiment["scene"] == str(scene_a.resolve())  # not as typed
    assert experiment["scene_sha256"] == hashlib.sha256(scene_a.read_bytes()).hexdigest()

    # From another folder, with its own ../sc/ok.toml: the saved run's scene, the same numbers.
    monkeypatch.chdir(b / "work")
    code, err = _run(capsys, "--config", str(saved / "config.toml"), "--out", str(tmp_path / "again"))
    assert code == 0, err
    again = tmp_path / "again" / "latest"
    assert (again / "metrics.json").read_bytes() == (saved / "metrics.json").read_bytes()
    assert (again / "config.toml").read_bytes() == (saved / "config.toml").read_bytes()

    # The scene file changed since: refused, one line naming the config file, the key and the scene.
    scene_a.write_text(_moved_post(scene_a.read_text(), 3.0), encoding="utf-8")
    code, err = _run(capsys, "--config", str(saved / "config.toml"), "--out", str(tmp_path / "stale"))
    assert code == 2 and err.count("\n") == 1, err
    assert f"{saved / 'config.toml'}: [experiment]: scene_sha256: the scene file {scene_a.resolve()} has changed" \
        in err, err
    assert not (tmp_path / "stale").exists() or not any((tmp_path / "stale").iterdir())

    # Another scene for the saved config (--scene or --set) is that scene's run: the old hash is dropped.
    for other in (["--scene", "../sc/ok.toml"], ["--set", "experiment.scene=../sc/ok.toml"]):
        code, err = _run(capsys, "--config", str(saved / "config.toml"), *other, "--out", str(tmp_path / "other"))
        assert code == 0, (other, err)
