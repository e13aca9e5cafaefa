"""What the public plugin protocol costs per sample.  Prints; asserts nothing.

    python benchmarks/plugins.py [--n 200000] [--repeat 3]

The example detector of docs/plugins.md (``RangeStep``, taken from the document as
printed) against the built-in ``range_jump``, which runs the same test through the
internal ``_track`` protocol and gives the same events and traces
(tests/integration/test_plugins.py).  The difference is the plugin path's checks of each
``step`` result (kind, Trace) and its one extra call per sample.  For scale, the
gradient detector's Python reference and its compiled kernel on the same stream.
One noisy room-like stream: a plane with a 3 m jump every 500 samples, 1 % invalid.
M samples/s of ``run`` (a fresh stream, with traces), CPU time, best of ``--repeat``.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import gradedge as ge  # noqa: E402

GAMMA = 0.0044


def doc_example():
    """The RangeStep class of docs/plugins.md, executed as printed."""
    code = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "plugins.md").read_text(encoding="utf-8"), re.S)[0]
    module = types.ModuleType("range_step")
    exec(compile(code, "docs/plugins.md", "exec"), module.__dict__)
    return module.RangeStep


def stream(n, seed=0):
    rng = np.random.default_rng(seed)
    r = 10.0 + 3.0 * ((np.arange(n) // 500) % 2) + rng.normal(0.0, 0.01, n)
    r[rng.random(n) < 0.01] = np.nan
    return r, np.full(n, 1e-4)


def best_time(fn, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    r, v = stream(args.n)
    RangeStep = doc_example()
    cases = [
        ("RangeStep plugin (docs/plugins.md)", lambda: RangeStep(GAMMA, gate=0.5)),
        ("range_jump built-in (internal protocol)", lambda: ge.DETECTORS["range_jump"](GAMMA, gate=0.5)),
        ("gradient, Python reference", lambda: ge.GradientEdgeDetector(GAMMA, kernel="python")),
        ("gradient, kernel auto (" + ge.KERNEL + ")", lambda: ge.GradientEdgeDetector(GAMMA)),
    ]
    same = repr(cases[0][1]().run(r, v).events) == repr(cases[1][1]().run(r, v).events)
    print(f"{args.n} samples, plugin and built-in events identical: {same}")
    print(f"{'detector':45s} {'M samples/s':>12s} {'µs/sample':>10s}")
    for label, make in cases:
        t = best_time(lambda: make().run(r, v), args.repeat)
        print(f"{label:45s} {args.n / t / 1e6:12.3f} {1e6 * t / args.n:10.2f}")


if __name__ == "__main__":
    main()
