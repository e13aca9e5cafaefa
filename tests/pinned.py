"""Pinned results of earlier implementations: the files of ``tests/fixtures/``.

Each file is gzip-compressed JSON (``<name>.json.gz``) or a numpy ``.npz`` (tables of
floats, where JSON text would be larger), written by the generator named
in ``tests/fixtures/README.md``: the inputs of a fixed, seeded corpus and the outputs
the old implementation gave on them.  Floats are written with Python's ``repr``, so
they read back bit for bit (NaN and ±inf as ``NaN``/``Infinity``, -0.0 keeps its sign).
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np

FIXTURES = Path(__file__).resolve().parent / "fixtures"


def load(name: str):
    """The parsed contents of ``tests/fixtures/<name>.json.gz``."""
    with gzip.open(FIXTURES / f"{name}.json.gz", "rt", encoding="utf-8") as f:
        return json.load(f)


def save(name: str, data) -> Path:
    """Write ``data`` to ``tests/fixtures/<name>.json.gz``; the same data gives the same
    bytes (no timestamp in the gzip header).  Returns the path."""
    path = FIXTURES / f"{name}.json.gz"
    text = json.dumps(data, separators=(",", ":"), allow_nan=True)
    with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", compresslevel=9, mtime=0) as f:
        f.write(text.encode("utf-8"))
    return path


def load_arrays(name: str) -> dict:
    """The arrays of ``tests/fixtures/<name>.npz`` as a dict of numpy arrays."""
    with np.load(FIXTURES / f"{name}.npz") as f:
        return {key: f[key] for key in f.files}


def save_arrays(name: str, arrays: dict) -> Path:
    """Write ``arrays`` to ``tests/fixtures/<name>.npz`` (compressed).  Returns the path."""
    path = FIXTURES / f"{name}.npz"
    np.savez_compressed(path, **arrays)
    return path
