"""The layout of the detector library ``gradedge/``: modules that use each other only
through public names, and source files a reader can hold in mind.

* no module of ``gradedge/`` imports a private (``_name``) name from another module,
  nor reaches one through an imported module (``module._name``); the compiled
  extension ``gradedge._kernel``, imported by its one wrapper
  (:mod:`gradedge.stream`), is the exception;
* no source file of ``gradedge/`` (Python, C, header) is over 600 lines.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
LIBRARY = ROOT / "gradedge"
MAX_LINES = 600
#: (importing module, imported private name): allowed, with the reason.
ALLOWED = {("gradedge/stream.py", "gradedge._kernel"): "the compiled extension, imported by its wrapper"}


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a name inside a module, not a submodule
        return False


def private_uses(source: str, where: str) -> list[str]:
    """The private names ``source`` takes from other ``gradedge`` modules: ``from
    gradedge.x import _y``, and ``m._y`` where ``m`` is a ``gradedge`` module it
    imported (dunder names are not private; a class's attributes are its own: a
    subclass extends its base's ``_KERNEL_METHODS``)."""
    tree = ast.parse(source)
    imported = set()
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "gradedge":
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                if alias.name.startswith("_") and (where, full) not in ALLOWED:
                    found.append(f"{where}:{node.lineno} from {node.module} import {alias.name}")
                if _is_module(full):
                    imported.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "gradedge":
                    imported.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                and isinstance(node.value, ast.Name) and node.value.id in imported):
            found.append(f"{where}:{node.lineno} {node.value.id}.{node.attr}")
    return sorted(found, key=lambda f: int(f.split(":")[1].split()[0]))


def test_the_check_finds_private_imports():
    bad = ("from gradedge.detector import _vector\n"
           "from gradedge import model as m\n"
           "m._secret(1)\n"
           "import gradedge.events\n"
           "gradedge._hidden\n")
    assert private_uses(bad, "gradedge/x.py") == ["gradedge/x.py:1 from gradedge.detector import _vector",
                                                  "gradedge/x.py:3 m._secret", "gradedge/x.py:5 gradedge._hidden"]
    fine = ("from gradedge.stream import Detector, NO_GATE\n"
            "class D(Detector):\n"
            "    _KERNEL_METHODS = Detector._KERNEL_METHODS + ('_predict',)\n"
            "    def _track(self, k, z, var):\n"
            "        return self._feature(k, z, None), NO_GATE\n"
            "import numpy as np\n"
            "np._private_of_numpy\n")
    assert private_uses(fine, "gradedge/x.py") == []
    assert private_uses("from gradedge import _kernel\n", "gradedge/stream.py") == []
    assert private_uses("from gradedge import _kernel\n", "gradedge/planar.py") != []


def test_no_module_of_gradedge_imports_a_private_name_of_another():
    found = []
    for path in sorted(LIBRARY.rglob("*.py")):
        found += private_uses(path.read_text(encoding="utf-8"), path.relative_to(ROOT).as_posix())
    assert found == []


@pytest.mark.parametrize("pattern", ["*.py", "*.c", "*.h"])
def test_no_source_file_of_gradedge_is_over_600_lines(pattern):
    files = sorted(LIBRARY.rglob(pattern))
    if pattern == "*.py":
        assert len(files) > 20
    long = {p.relative_to(ROOT).as_posix(): n for p in files
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert long == {}
