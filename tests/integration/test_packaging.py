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
  the header;
* the association's extension likewise from every ``experiments/scoring/_assoc*.c``;
* the layout's rules: no module name repeats across the four folders (a CLI command's
  module is ``cmd_<command>``), no private name is imported from another module (the
  compiled extensions only by their wrappers), no tracked ``.py``/``.c``/``.h`` file is
  over 600 lines, and the layers point one way (``gradedge`` imports none of
  sim/scenes/experiments, ``scenes`` no ``sim``).
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = {"gradedge": "gradedge", "sim": "gradedge.sim", "scenes": "gradedge.scenes",
           "experiments": "gradedge.experiments"}
#: Folders of data the install ships, listed as packages (no __init__.py).
DATA_PACKAGES = {"gradedge.experiments.golden": "experiments/golden", "gradedge.scenes.assets": "scenes/assets"}


def test_package_list_matches_the_folders():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert cfg["package-dir"] == {v: k for k, v in FOLDERS.items()}
    want = set()
    for folder, name in FOLDERS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            want.add(".".join((name, *rel)))
    assert all((ROOT / folder).is_dir() and not (ROOT / folder / "__init__.py").exists()
               for folder in DATA_PACKAGES.values())
    assert set(cfg["packages"]) == want | set(DATA_PACKAGES)
    assert all(p == "gradedge" or p.startswith("gradedge.") for p in cfg["packages"])


def test_the_install_has_nothing_to_warn_about():
    # setuptools warns on every build about a license table (deprecated: an SPDX string)
    # and about data folders that are not listed as packages; the Makefile's -qq keeps its
    # notes on editable installs (no fault of ours) off the console, errors still shown
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert isinstance(project["license"], str)
    lines = (ROOT / "Makefile").read_text().splitlines()
    # the two installers' quiet flags, each defined once: uv's -q (its -qq hides errors
    # too), pip's -qq; every install goes through one of them
    assert [line for line in lines if "pip install" in line] == [
        "UV_INSTALL := $(BIN)/uv pip install -q --python $(BIN)/python"]
    assert [line for line in lines if line.startswith("PIP_QUIET")] == [
        "PIP_QUIET := install -qq --disable-pip-version-check"]
    calls = [line for line in lines if re.search(r"-m pip (?!--version)|\$\(UV_INSTALL\)", line)]
    assert len(calls) >= 5 and all("$(PIP_QUIET)" in line or "$(UV_INSTALL)" in line for line in calls), calls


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
    from gradedge.experiments.scoring import association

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
                if name == "gradedge.experiments.scoring._assoc":
                    raise ImportError("this CPU has no POPCNT instruction (test)")
        sys.meta_path.insert(0, NoAssoc())
        from gradedge.experiments.scoring import association
        assert association.KERNEL == "python" and "POPCNT" in association.ASSOC_UNAVAILABLE
    """
    proc = _run(textwrap.dedent(block_assoc) + textwrap.dedent(code))
    assert proc.returncode == 0, proc.stderr
    assert "pure-Python association: this CPU has no POPCNT instruction (test)" in flat(proc), flat(proc)

    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, cwd=ROOT.parent,
                          timeout=120, env={**__import__("os").environ, "GRADEDGE_KERNEL": "python"})
    assert proc.returncode == 0, proc.stderr
    assert "(GRADEDGE_KERNEL=python)" in flat(proc) and "pure-Python association" in flat(proc), flat(proc)


def test_version_names_the_protocols_path_and_why_it_is_not_compiled():
    # The per-feature protocol's inner loops the same way: compiled, forced to Python by
    # GRADEDGE_KERNEL, or not importable (with the import's reason).
    from gradedge.experiments.scoring import protocol

    code = """
        import contextlib, io
        from gradedge.experiments import cli
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            try:
                cli.main(["--version"])
            except SystemExit as e:
                assert e.code in (0, None), e.code
        print(" ".join(out.getvalue().split()))
    """
    proc = _run(code)
    assert proc.returncode == 0, proc.stderr
    want = "compiled protocol)" if protocol.KERNEL == "c" else "pure-Python protocol"
    assert want in proc.stdout, proc.stdout
    block = """
        import importlib.abc, sys
        class NoProtocol(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "gradedge.experiments.scoring._protocol":
                    raise ImportError("no C compiler at install (test)")
        sys.meta_path.insert(0, NoProtocol())
        from gradedge.experiments.scoring import protocol
        assert protocol.KERNEL == "python"
    """
    proc = _run(textwrap.dedent(block) + textwrap.dedent(code))
    assert proc.returncode == 0, proc.stderr
    assert "pure-Python protocol: no C compiler at install (test))" in proc.stdout, proc.stdout
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, cwd=ROOT.parent,
                          timeout=120, env={**__import__("os").environ, "GRADEDGE_KERNEL": "python"})
    assert proc.returncode == 0, proc.stderr
    assert "pure-Python protocol (GRADEDGE_KERNEL=python))" in proc.stdout, proc.stdout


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


def test_the_association_is_built_from_every_assoc_source_and_the_stamp_lists_them():
    # The same for gradedge.experiments.scoring._assoc: setup.py's ASSOC_SOURCES and
    # ASSOC_HEADERS, the Makefile's ASSOC_C.
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    lists = {t.id: ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
             for t in node.targets if isinstance(t, ast.Name) and t.id in ("ASSOC_SOURCES", "ASSOC_HEADERS")}
    folder = ROOT / "experiments" / "scoring"
    sources = sorted(p.relative_to(ROOT).as_posix() for p in folder.glob("_assoc*.c"))
    headers = sorted(p.relative_to(ROOT).as_posix() for p in folder.glob("_assoc*.h"))
    assert len(sources) > 1 and sorted(lists["ASSOC_SOURCES"]) == sources
    assert sorted(lists["ASSOC_HEADERS"]) == headers
    make = (ROOT / "Makefile").read_text(encoding="utf-8").replace("\\\n", " ")
    stamp = next(line for line in make.splitlines() if line.startswith("ASSOC_C :="))
    assert sorted(stamp.split(":=", 1)[1].split()) == sorted(sources + headers)
    assert any(line.startswith("$(STAMP):") and "$(ASSOC_C)" in line for line in make.splitlines())



def test_the_protocol_is_built_from_every_protocol_source_and_the_stamp_lists_them():
    # The same for gradedge.experiments.scoring._protocol: PROTOCOL_SOURCES and
    # PROTOCOL_HEADERS, the Makefile's PROTOCOL_C.
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    lists = {t.id: ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
             for t in node.targets if isinstance(t, ast.Name) and t.id in ("PROTOCOL_SOURCES", "PROTOCOL_HEADERS")}
    folder = ROOT / "experiments" / "scoring"
    sources = sorted(p.relative_to(ROOT).as_posix() for p in folder.glob("_protocol*.c"))
    headers = sorted(p.relative_to(ROOT).as_posix() for p in folder.glob("_protocol*.h"))
    assert len(sources) > 1 and sorted(lists["PROTOCOL_SOURCES"]) == sources
    assert sorted(lists["PROTOCOL_HEADERS"]) == headers
    make = (ROOT / "Makefile").read_text(encoding="utf-8").replace("\\\n", " ")
    stamp = next(line for line in make.splitlines() if line.startswith("PROTOCOL_C :="))
    assert sorted(stamp.split(":=", 1)[1].split()) == sorted(sources + headers)
    assert any(line.startswith("$(STAMP):") and "$(PROTOCOL_C)" in line for line in make.splitlines())


def test_the_embree_pass_is_built_from_its_source_and_the_stamp_lists_it():
    # The same for gradedge.sim._embree_hits: setup.py's EMBREE_SOURCES (one file, no
    # header), the Makefile's EMBREE_C.
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    lists = {t.id: ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
             for t in node.targets if isinstance(t, ast.Name) and t.id == "EMBREE_SOURCES"}
    sources = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "sim").glob("_embree*.[ch]"))
    assert sources == ["sim/_embree_hits.c"] and sorted(lists["EMBREE_SOURCES"]) == sources
    make = (ROOT / "Makefile").read_text(encoding="utf-8").replace("\\\n", " ")
    stamp = next(line for line in make.splitlines() if line.startswith("EMBREE_C :="))
    assert sorted(stamp.split(":=", 1)[1].split()) == sources
    assert any(line.startswith("$(STAMP):") and "$(EMBREE_C)" in line for line in make.splitlines())

# --------------------------------------------------------------------------- layout rules
MAX_LINES = 600
#: Compiled extensions and the one module that imports each (its wrapper).
EXTENSIONS = {"gradedge._kernel": "gradedge.stream", "gradedge.experiments.scoring._assoc":
              "gradedge.experiments.scoring.assoc_dispatch",
              "gradedge.experiments.scoring._protocol": "gradedge.experiments.scoring.protocol_fast",
              "gradedge.sim._embree_hits": "gradedge.sim.embree_backend"}


def _modules():
    """(installed dotted name, path) of every module of the four package folders."""
    for folder, name in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("").parts
            if rel[-1] == "__init__":
                rel = rel[:-1]
            yield ".".join((name, *rel)), path


def _imports(path: Path, dotted: str):
    """(imported module, imported name or None, line) of every import in ``path``, at any
    depth (lazy imports included), relative ones resolved against ``dotted``."""
    import ast

    package = dotted if path.name == "__init__.py" else dotted.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            for alias in node.names:
                yield base, alias.name, node.lineno


def test_no_module_name_means_two_things():
    # One basename, one module: across gradedge/, sim/, scenes/ and experiments/ no two
    # modules (nor a module and a package) share a name, so "features", "config" or
    # "compare" each name one thing; a CLI command's module is cmd_<command>, never the
    # name of the module that implements the command.
    seen: dict[str, list[str]] = {}
    for dotted, path in _modules():
        if path.name != "__init__.py":
            seen.setdefault(path.stem, []).append(dotted)
        elif "." in dotted:
            seen.setdefault(dotted.rpartition(".")[2], []).append(dotted)
    twice = {name: where for name, where in seen.items() if len(where) > 1}
    assert not twice, twice


def test_no_private_name_is_imported_from_another_module():
    # A name another module needs is public in the module that owns it; the compiled
    # extensions (_kernel, _assoc, _protocol) are imported by their own wrapper only.
    bad = []
    for dotted, path in _modules():
        for module, name, line in _imports(path, dotted):
            target = module if name is None else f"{module}.{name}"
            private = [p for p in target.split(".") if p.startswith("_") and not p.startswith("__")]
            if not private:
                continue
            if EXTENSIONS.get(target) == dotted:
                continue
            bad.append(f"{path.relative_to(ROOT)}:{line}: {target}")
    assert not bad, "\n".join(bad)


def _tracked_sources() -> list[str]:
    """The .py, .c and .h files git tracks (every folder: tests and benchmarks too)."""
    out = subprocess.run(["git", "ls-files", "*.py", "*.c", "*.h"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:  # not a git checkout (an unpacked sdist): the files on disk
        skip = {".venv", "build", ".git"}
        return sorted(str(p.relative_to(ROOT)) for ext in ("py", "c", "h") for p in ROOT.rglob(f"*.{ext}")
                      if not skip & set(p.relative_to(ROOT).parts))
    return out.stdout.split()


def test_no_source_file_is_longer_than_600_lines():
    files = _tracked_sources()
    assert "experiments/scoring/association.py" in files and "tests/integration/test_packaging.py" in files
    long = {}
    for rel in files:
        path = ROOT / rel
        if not path.is_file():  # deleted in the work tree, not yet in the index
            continue
        with open(path, "rb") as fh:
            n = sum(1 for _ in fh)
        if n > MAX_LINES:
            long[rel] = n
    assert not long, long


def test_layers_point_one_way():
    # scenes -> sim -> gradedge <- experiments: the detector library imports none of the
    # others (not even lazily, inside a function), scenes neither sim nor experiments,
    # sim not experiments.
    forbidden = {"gradedge": ("gradedge.sim", "gradedge.scenes", "gradedge.experiments"),
                 "gradedge.scenes": ("gradedge.sim", "gradedge.experiments"),
                 "gradedge.sim": ("gradedge.experiments",)}
    bad = []
    for dotted, path in _modules():
        layer = next((p for p in ("gradedge.scenes", "gradedge.sim", "gradedge.experiments") if
                      dotted == p or dotted.startswith(p + ".")), "gradedge")
        for module, name, line in _imports(path, dotted):
            target = module if name is None else f"{module}.{name}"
            if any(target == f or target.startswith(f + ".") for f in forbidden.get(layer, ())):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {target}")
    assert not bad, "\n".join(bad)
