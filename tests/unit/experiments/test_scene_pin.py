"""A config's scene pinned (issue 25, case 7): a shipped name kept, a file by its real
absolute path, the file's SHA-256 saved and checked, another scene dropping the hash."""

from __future__ import annotations

import hashlib
import shutil

import pytest

import gradedge.scenes as scenes
from gradedge.experiments.config import ConfigError, ExperimentConfig, load_config

SMALL = scenes.scene_path("small")


def _scene_in(folder):
    path = folder / "ok.toml"
    path.write_text(SMALL.read_text(encoding="utf-8"), encoding="utf-8")
    return path


def test_shipped_scenes_keep_their_name_and_gain_their_hash(tmp_path):
    config = ExperimentConfig(scene="small").pinned()
    assert config.scene == "small" and config.scene_sha256 == hashlib.sha256(SMALL.read_bytes()).hexdigest()
    assert config.pinned() == config
    assert "scene_sha256" not in ExperimentConfig().to_dict()["experiment"]  # unpinned: what `config dump` prints
    text = tmp_path / "c.toml"
    text.write_text(f'[experiment]\nscene = "small"\nscene_sha256 = "{"0" * 64}"\n')
    with pytest.raises(ConfigError, match=r"\[experiment\]: scene_sha256: the scene file .*small.toml has changed"):
        load_config(text).pinned()
    assert load_config(text, scene="wall").pinned().scene == "wall"  # another scene: the old hash dropped


@pytest.mark.parametrize("value", ["abc", "G" * 64, "0" * 63, 12])
def test_a_bad_scene_hash_names_the_key(tmp_path, value):
    path = tmp_path / "c.toml"
    path.write_text(f'[experiment]\nscene = "small"\nscene_sha256 = {value!r}\n'.replace("'", '"'))
    with pytest.raises(ConfigError, match=r"c.toml: \[experiment\]: scene_sha256: expected the scene file's SHA-256"):
        load_config(path)


def test_a_symlinked_scene_is_saved_as_its_real_file(tmp_path):
    real = _scene_in(tmp_path)
    link = tmp_path / "link.toml"
    link.symlink_to(real)
    assert ExperimentConfig(scene=str(link)).pinned().scene == str(real.resolve())
    shutil.copy(real, tmp_path / "copy.toml")
    assert ExperimentConfig(scene=str(tmp_path / "copy.toml")).pinned().scene_sha256 == \
        ExperimentConfig(scene=str(link)).pinned().scene_sha256
