"""Packaging: one namespace, a core that installs alone.

* every folder with an ``__init__.py`` under ``gradedge/``, ``sim/``, ``scenes/`` and
  ``experiments/`` is in pyproject's package list under its ``gradedge.`` name, and
  nothing else is (a new subpackage cannot be forgotten, nor a generic top-level
  name installed);
* the core (``gradedge`` without ``gradedge.sim``/``scenes``/``experiments``) runs with
  numpy alone: in a subprocess whose imports of scipy, pybullet, trimesh, matplotlib,
  tqdm and rosbags fail, every built-in detector runs, ``gradedge --version`` and
  ``gradedge list detectors`` work, and a command that needs the simulator fails
  with one line naming the extra to install;
* the compiled kernel is built from every ``gradedge/_kernel*.c`` (setup.py's
  ``KERNEL_SOURCES``), and the Makefile's install stamp depends on each of them and
  the header.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"gradedge": "gradedge", "sim": "gradedge.sim", "scenes": "gradedge.scenes",
           "experiments": "gradedge.experiments"}


def test_package_list_matches_the_folders():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert cfg["package-dir"] == {v: k for k, v in FOLDERS.items()}
    want = set()
    for folder, name in FOLDERS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            want.add(".".join((name, *rel)))
    assert set(cfg["packages"]) == want
    assert all(p == "gradedge" or p.startswith("gradedge.") for p in cfg["packages"])


BLOCKER = textwrap.dedent("""
    import importlib.abc, sys
    HEAVY = {"scipy", "pybullet", "trimesh", "matplotlib", "tqdm", "rosbags"}
    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in HEAVY:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    sys.meta_path.insert(0, Block())
    for m in list(sys.modules):
        if m.split(".")[0] in HEAVY:
            del sys.modules[m]
""")


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCKER + textwrap.dedent(code)], capture_output=True, text=True,
                          cwd=ROOT.parent, timeout=120)


def test_core_runs_with_numpy_alone():
    proc = _run("""
        import numpy as np, gradedge as ge
        r = 10.0 + np.r_[np.zeros(100), np.full(100, 3.0)]
        v = np.full(r.size, 1e-4)
        for name in sorted(ge.DETECTORS):
            res = ge.detect(r, v, 0.01, detector=name)
            assert res.indices.dtype.kind == "i", name
        assert not any(m.split(".")[0] in {"scipy", "pybullet", "trimesh", "matplotlib"} for m in sys.modules)
        assert not any(m.startswith(("gradedge.sim", "gradedge.scenes", "gradedge.experiments")) for m in sys.modules)
        print("ok", len(ge.DETECTORS))
    """)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok")


def test_cli_without_the_harness_extras_says_what_to_install():
    proc = _run("""
        from gradedge.experiments import cli
        import contextlib, io
        assert cli.main(["list", "detectors"]) == 0
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = cli.main(["repeatability", "--scene", "small", "--no-figures", "--quiet"])
        print(rc)
        print(err.getvalue())
    """)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert "gradient" in proc.stdout
    rc_line = [ln for ln in lines if ln.strip().isdigit()][-1]
    assert rc_line == "2"
    err = proc.stdout[proc.stdout.rindex(rc_line) + 1:].strip()
    assert len(err.splitlines()) == 1
    assert "pip install 'gradedge[" in err and "not installed" in err


def test_version_names_both_kernels_and_why_one_is_not_used():
    # The detectors' kernel and the association's: compiled, forced to Python by
    # GRADEDGE_KERNEL, or not importable (with the import's reason, e.g. a CPU the
    # -mpopcnt build refuses), each said as it is.
    import gradedge as ge
    from gradedge.experiments import association

    def flat(proc):  # argparse wraps the version line
        return " ".join(proc.stdout.split())

    code = """
        import contextlib, io, sys
        from gradedge.experiments import cli
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            try:
                cli.main(["--version"])
            except SystemExit as e:
                assert e.code in (0, None), e.code
        print(out.getvalue().strip())
    """
    proc = _run(code)  # scipy, trimesh, matplotlib ... blocked: --version needs none of them
    assert proc.returncode == 0, proc.stderr
    want_kernel = "compiled C kernel" if ge.KERNEL == "c" else "pure-Python kernel"
    want_assoc = "compiled association" if association.KERNEL == "c" else "pure-Python association"
    assert flat(proc).startswith(f"gradedge {ge.__version__} ("), flat(proc)
    assert want_kernel in flat(proc) and want_assoc in flat(proc), flat(proc)

    block_assoc = """
        import importlib.abc, sys
        class NoAssoc(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "gradedge.experiments._assoc":
                    raise ImportError("this CPU has no POPCNT instruction (test)")
        sys.meta_path.insert(0, NoAssoc())
        from gradedge.experiments import association
        assert association.KERNEL == "python" and "POPCNT" in association.ASSOC_UNAVAILABLE
    """
    proc = _run(textwrap.dedent(block_assoc) + textwrap.dedent(code))
    assert proc.returncode == 0, proc.stderr
    assert "pure-Python association: this CPU has no POPCNT instruction (test)" in flat(proc), flat(proc)

    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, cwd=ROOT.parent,
                          timeout=120, env={**__import__("os").environ, "GRADEDGE_KERNEL": "python"})
    assert proc.returncode == 0, proc.stderr
    assert "(GRADEDGE_KERNEL=python)" in flat(proc) and "pure-Python association" in flat(proc), flat(proc)


def test_the_kernel_is_built_from_every_kernel_source_and_the_stamp_lists_them():
    # gradedge._kernel is one extension from several C files: setup.py's list holds
    # each of them (a file left out would fail the link, and the optional extension
    # would silently be missing), and the Makefile's install stamp depends on each
    # source and the header (an edit to one must rebuild the venv's extension).
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    lists = {t.id: ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
             for t in node.targets if isinstance(t, ast.Name) and t.id in ("KERNEL_SOURCES", "KERNEL_HEADERS")}
    sources = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "gradedge").glob("_kernel*.c"))
    headers = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "gradedge").glob("_kernel*.h"))
    assert len(sources) > 1 and sorted(lists["KERNEL_SOURCES"]) == sources
    assert sorted(lists["KERNEL_HEADERS"]) == headers
    make = (ROOT / "Makefile").read_text(encoding="utf-8").replace("\\\n", " ")
    stamp = next(line for line in make.splitlines() if line.startswith("KERNEL_C :="))
    assert sorted(stamp.split(":=", 1)[1].split()) == sorted(sources + headers)
    assert any(line.startswith("$(STAMP):") and "$(KERNEL_C)" in line for line in make.splitlines())
