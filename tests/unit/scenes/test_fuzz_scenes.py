"""Fuzzing scene files and config files (issue 14): whatever the text, loading ends in a
loaded scene or config or in a GradedgeError, never another exception, and touches no
file.

Inputs: the shipped ``small`` scene (with a mesh object added), the default
experiment config and the default real-log config, each mutated (values replaced by
random or hostile ones — NaN, ±inf, 1e300, huge integers, strings, lists, tables —,
keys deleted, random keys added), serialised back to TOML; the same texts cut and
shuffled line by line; random text; random bytes.  ``make fuzz`` (``GRADEDGE_FUZZ_SCALE=N``) runs
N times 60 random examples per test.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import subprocess
import tomllib
from pathlib import Path

import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gradedge.scenes as scenes
from gradedge.experiments.config import ExperimentConfig, load_config
from gradedge.experiments.run_config import RunConfig, SensorTable, load_run_config
from gradedge.errors import GradedgeError
from gradedge.scenes import Scene
from tests.helpers import examples

# random inputs by the hundred: the full suite and `make fuzz` run them, the edit loop not
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[3]
# 60 examples each keep the module to a few seconds; `make fuzz` searches harder
FUZZ = settings(max_examples=examples(60), deadline=None,
                suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- TOML text


def _key(k: str) -> str:
    return json.dumps(k, ensure_ascii=False)


def toml_value(v) -> str:
    """TOML text of a value; tables become inline tables (so objects become an array of
    inline tables).  Strings are JSON-quoted, which TOML reads the same way except for
    a few characters (DEL and such): those texts are then invalid TOML, also an input."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(doc: dict) -> str:
    return "\n".join(f"{_key(k)} = {toml_value(v)}" for k, v in doc.items()) + "\n"


_HOSTILE = [0, -1, 1, 2**63 - 1, -(2**63), 10**30, 0.0, -0.0, 1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan,
            "", "x", "../../etc/passwd", "/dev/zero", "box.obj", True, False]
# empty containers built afresh: a shared [] would collect the edits of every example
_LEAVES = st.one_of(st.sampled_from(_HOSTILE), st.builds(list), st.builds(dict), st.booleans(), st.integers(-20, 20),
                    st.floats(-30.0, 30.0), st.text(max_size=8))
VALUES = st.recursive(_LEAVES, lambda c: st.one_of(st.lists(c, max_size=4),
                                                   st.dictionaries(st.text(max_size=6), c, max_size=3)),
                      max_leaves=8)


def _containers(node, path=()):
    yield path, node
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        if isinstance(v, (dict, list)):
            yield from _containers(v, path + (k,))


def mutate(data, template: dict) -> dict:
    """A copy of ``template`` with 1-4 random edits drawn from hypothesis ``data``."""
    doc = copy.deepcopy(template)
    for _ in range(data.draw(st.integers(1, 4), label="edits")):
        nodes = list(_containers(doc))
        _, node = nodes[data.draw(st.integers(0, len(nodes) - 1), label="node")]
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        action = data.draw(st.sampled_from(["set", "delete", "add"]) if keys else st.just("add"), label="action")
        if action == "add":
            value = data.draw(VALUES, label="value")
            if isinstance(node, dict):
                node[data.draw(st.one_of(st.text(max_size=10), st.sampled_from(keys or ["x"])), label="key")] = value
            else:
                node.append(value)
        else:
            k = data.draw(st.sampled_from(keys), label="key")
            if action == "delete":
                del node[k]
            else:
                node[k] = data.draw(VALUES, label="value")
    return doc


def shuffled_lines(data, text: str) -> str:
    lines = text.splitlines()
    keep = data.draw(st.lists(st.integers(0, len(lines) - 1), max_size=len(lines) + 3), label="lines")
    return "\n".join(lines[i] for i in keep) + "\n"


# --------------------------------------------------------------------------- fixtures


def _tracked_digest() -> dict:
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout.split(b"\0")
    out = {}
    for name in filter(None, files):
        p = ROOT / name.decode()
        if p.is_file():
            st_ = p.stat()
            out[name] = (st_.st_size, st_.st_mtime_ns, hashlib.sha1(p.read_bytes()).hexdigest())
    return out


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """The folder the fuzzed files are written to, with a mesh file beside them; after
    the module, neither it (but the fuzzed file itself) nor any tracked file changed."""
    d = tmp_path_factory.mktemp("fuzz")
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    box.apply_translation((0.0, 0.0, 0.5))
    box.export(d / "box.obj")
    before_repo = _tracked_digest()
    before_dir = {p.name: p.read_bytes() for p in d.iterdir()}
    yield d
    after_dir = {p.name: p.read_bytes() for p in d.iterdir() if p.name != "fuzz.toml"}
    assert after_dir == before_dir, "fuzzing wrote or changed a file beside the input"
    assert _tracked_digest() == before_repo, "fuzzing changed a tracked file of the repository"


def _scene_template() -> dict:
    doc = tomllib.loads(scenes.scene_path("small").read_text(encoding="utf-8"))
    doc["objects"].append({"name": "box", "kind": "mesh", "pose": {"x": 4.0, "y": 4.0, "yaw_deg": 10.0},
                           "params": {"file": "box.obj", "scale": [1.0, 2.0, 1.0]}})
    return doc


SCENE = _scene_template()
CONFIG = ExperimentConfig().to_dict()
LOG_CONFIG = RunConfig(log="x.log").to_dict()
SENSOR_CONFIG = RunConfig(sensor=SensorTable()).to_dict()
SCENE_RUN_CONFIG = RunConfig().to_dict()


def _write(workdir: Path, content) -> Path:
    path = workdir / "fuzz.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def _scene_ends_well(path: Path):
    try:
        result = scenes.load(path)
    except GradedgeError as exc:
        assert str(path) in str(exc), str(exc)  # the error names the file
        return None
    assert isinstance(result, Scene) and len(result.objects) >= 1
    return result


def _configs_end_well(path: Path):
    for loader, kind in ((load_config, ExperimentConfig), (load_run_config, RunConfig)):
        try:
            result = loader(path)
        except GradedgeError:
            continue
        assert isinstance(result, kind)


# --------------------------------------------------------------------------- scenes


def test_the_templates_load_unmutated(workdir):
    assert len(_scene_ends_well(_write(workdir, toml_text(SCENE))).objects) == 4
    assert load_config(_write(workdir, toml_text(CONFIG))).to_dict() == CONFIG
    for tables in (SCENE_RUN_CONFIG, LOG_CONFIG, SENSOR_CONFIG):  # every source's config reads back as itself
        assert load_run_config(_write(workdir, toml_text(tables))).to_dict() == tables


@FUZZ
@given(data=st.data())
def test_mutated_scenes(workdir, data):
    _scene_ends_well(_write(workdir, toml_text(mutate(data, SCENE))))


@FUZZ
@given(data=st.data())
def test_cut_and_shuffled_scene_text(workdir, data):
    _scene_ends_well(_write(workdir, shuffled_lines(data, scenes.scene_path("small").read_text(encoding="utf-8"))))


@FUZZ
@given(text=st.text(max_size=300))
def test_random_text_as_scene_and_config(workdir, text):
    path = _write(workdir, text)
    _scene_ends_well(path)
    _configs_end_well(path)


@FUZZ
@given(blob=st.binary(max_size=300))
def test_random_bytes_as_scene_and_config(workdir, blob):
    path = _write(workdir, blob)
    _scene_ends_well(path)
    _configs_end_well(path)


# --------------------------------------------------------------------------- configs


@FUZZ
@given(data=st.data())
def test_mutated_experiment_configs(workdir, data):
    _configs_end_well(_write(workdir, toml_text(mutate(data, CONFIG))))


@FUZZ
@given(data=st.data())
def test_mutated_log_configs(workdir, data):
    _configs_end_well(_write(workdir, toml_text(mutate(data, LOG_CONFIG))))


def _detector_parameters() -> list[tuple[str, str]]:
    import inspect

    from gradedge import DETECTORS

    return [(name, p) for name, cls in sorted(DETECTORS.items()) for p in inspect.signature(cls).parameters
            if p not in ("angle_increment", "range_min", "range_max", "update")]


@FUZZ
@given(choice=st.sampled_from(_detector_parameters()), value=VALUES, sigma=VALUES)
def test_hostile_detector_parameters_and_log_sigma(workdir, choice, value, sigma):
    """Every detector's own parameters (and the log's σ) set to hostile values."""
    name, param = choice
    doc = copy.deepcopy(LOG_CONFIG)
    doc["detector"] = {"name": name, **({"gate": value} if param == "gate" else {"params": {param: value}})}
    doc["log"]["range_sigma"] = sigma
    _configs_end_well(_write(workdir, toml_text(doc)))
