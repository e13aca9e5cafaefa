"""Association speed: the Python path of gradedge.experiments.scoring.association against its compiled twin.

Prints milliseconds per call of each and the ratio; no asserts.  (The exhaustive
search it replaced is pinned by its results in ``tests/fixtures/``, not kept as code.)
Cases:

* the chance-draw case: 5 poses × 50 random features at the 4 default radii, both
  uniform in a 20 m square and along the walls of a 20 m × 20 m room (random valid
  beams of a scan lie on walls, so clusters are chains);
* n poses (12, 16, 20, 50) each seeing ~40 of the same 40 world points with 0.05 m
  noise, plus 10 random clutter points, at 0.1, 0.2, 0.5 and 1.0 m;
* one chance baseline (200 draws, 5 scans of 700 wall samples, 9–21 features each):
  a loop of one ``rng.choice`` per pose and one ``repeat_counts`` call per draw,
  against :func:`gradedge.experiments.scoring.chance.chance_baseline`'s batched draws;
* fr079-like chance draws (the chance baseline's inner loop on the real log): five
  scans ~1 m of travel apart, 30–60 random valid samples of each as world points, the
  4 default radii; ``repeat_counts`` on the Python path and compiled
  (``gradedge.experiments.scoring._assoc``).  Skipped with a message when the log is absent.

Where the extension is not built the compiled column prints "—".

Run: ``.venv/bin/python benchmarks/association.py``
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from gradedge.experiments.scoring import assoc_dispatch, association
from gradedge.experiments.scoring.association import DEFAULT_RADII, associate, associate_radii, repeat_counts

FR079 = Path(__file__).resolve().parents[2] / "shared" / "data" / "fr079" / "fr079.log"


def uniform_case(rng, n_poses=5, n=50, side=20.0):
    return [rng.uniform(0, side, size=(n, 2)) for _ in range(n_poses)]


def wall_case(rng, n_poses=5, n=50, side=20.0):
    """Points on the four walls of a square room (perimeter 4·side)."""
    out = []
    for _ in range(n_poses):
        t = rng.uniform(0, 4 * side, n)
        w, s = (t // side).astype(int), t % side
        w = w[:, None]
        xy = np.select([w == 0, w == 1, w == 2], [np.c_[s, 0 * s], np.c_[side + 0 * s, s],
                                                  np.c_[side - s, side + 0 * s]], np.c_[0 * s, side - s])
        out.append(xy)
    return out


def scene_case(rng, n_poses, n_world=40, noise=0.05, clutter=10, side=20.0, p_seen=1.0):
    world = rng.uniform(0, side, size=(n_world, 2))
    out = []
    for _ in range(n_poses):
        seen = world[rng.random(n_world) < p_seen]
        out.append(np.concatenate([seen + rng.normal(0, noise, seen.shape),
                                   rng.uniform(0, side, size=(clutter, 2))]))
    return out


def per_call(fn, budget=1.0, min_calls=3):
    """Mean seconds per call of ``fn`` over at least ``min_calls`` calls and ~budget s."""
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        el = time.perf_counter() - t0
        if calls >= min_calls and el >= budget:
            return el / calls
        if el > 30 * budget:  # a very slow call: stop after it
            return el / calls


def on(kernel, fn, **kw):
    """Seconds per call of ``fn`` with the association's path forced to ``kernel``; None
    for ``"c"`` where the extension is not built."""
    if kernel == "c" and assoc_dispatch._assoc is None:
        return None
    before = association.KERNEL
    association.KERNEL = kernel
    try:
        return per_call(fn, **kw)
    finally:
        association.KERNEL = before


def row(name, python, compiled):
    if compiled is None:
        print(f"{name:58s} {python * 1e3:10.3f} {'—':>10s}     —")
    else:
        print(f"{name:58s} {python * 1e3:10.3f} {compiled * 1e3:10.3f} {python / compiled:8.1f}×")


def fr079_draws(path=FR079, n_windows=13, draws=8, seed=79):
    """Chance-like draws on the real log, or None if it is absent.

    Windows of five scans ~1 m of travel apart, spread over the log; per window
    ``draws`` draws of 30–60 random valid samples per scan (``scan.points()[scan.valid]``).
    """
    if not Path(path).is_file():
        return None
    from gradedge.io import read_scans

    scans = read_scans(path).scans
    chain, travel, last, at = [], 0.0, None, None
    for i, s in enumerate(scans):
        if last is not None:
            travel += float(np.hypot(s.pose[0] - last[0], s.pose[1] - last[1]))
        last = s.pose
        if at is None or travel - at >= 1.0:
            chain.append(i)
            at = travel
    rng = np.random.default_rng(seed)
    starts = np.linspace(0, len(chain) - 5, n_windows).astype(int)
    out = []
    for w in starts:
        cand = [scans[i].points()[scans[i].valid] for i in chain[w:w + 5]]
        for _ in range(draws):
            out.append([c[rng.choice(len(c), min(len(c), int(rng.integers(30, 61))), replace=False)]
                        for c in cand])
    return out


def fr079_rows(radii):
    cases = fr079_draws()
    if cases is None:
        print(f"fr079-like chance draws: skipped, {FR079} not found")
        return
    it = iter(range(10**9))

    def pick():
        return cases[next(it) % len(cases)]

    def fn():
        return repeat_counts(pick(), radii)

    row(f"fr079 chance draws (5×30–60, {len(cases)} draws), 4 radii: repeat_counts",
        on("python", fn, budget=2.0), on("c", fn, budget=2.0))


def chance_rows(radii, draws=200):
    """One chance baseline: a loop of one call per draw against the batched draws."""
    from gradedge.experiments.scoring.chance import chance_baseline

    rng = np.random.default_rng(7)
    cand = wall_case(rng, n=700)
    ks = [13, 15, 9, 16, 21]

    def loop():
        g = np.random.default_rng(0)
        for _ in range(draws):
            repeat_counts([c[g.choice(len(c), k, replace=False)] for c, k in zip(cand, ks)], radii)

    def batched():
        chance_baseline(cand, ks, radii, rng=np.random.default_rng(0), draws=draws)

    print(f"chance baseline, {draws} draws of 5×(9–21 of 700), compiled path: per-draw loop "
          f"{per_call(loop) * 1e3:.3f} ms, batched {per_call(batched) * 1e3:.3f} ms")


def main():
    radii = DEFAULT_RADII
    print(f"repeat_counts runs on: {association.KERNEL} (rows below force each path where named)")
    print(f"{'case':58s} {'Python ms':>10s} {'C ms':>10s}  ratio")
    for label, make in (("uniform 20 m", uniform_case), ("walls 20 m room", wall_case)):
        rng = np.random.default_rng(1)
        cases = [make(rng) for _ in range(20)]
        it = iter(range(10**9))

        def pick():
            return cases[next(it) % len(cases)]

        def counts():
            return repeat_counts(pick(), radii)

        def groups():
            return associate_radii(pick(), radii)

        row(f"5×50 {label}, 4 radii: repeat_counts", on("python", counts), on("c", counts))
        row(f"5×50 {label}, 4 radii: associate_radii", on("python", groups), on("c", groups))
    for n_poses in (12, 16, 20, 50):
        pts = scene_case(np.random.default_rng(n_poses), n_poses)

        def groups():
            return associate_radii(pts, radii)

        def counts():
            return repeat_counts(pts, radii)

        row(f"{n_poses} poses × ~48 (40 world + 10 clutter), 4 radii: associate",
            on("python", groups, budget=0.5, min_calls=1), on("c", groups, budget=0.5, min_calls=1))
        row(f"{n_poses} poses, 4 radii: repeat_counts",
            on("python", counts, budget=0.5, min_calls=1), on("c", counts, budget=0.5, min_calls=1))
    chance_rows(radii)
    fr079_rows(radii)
    pts = scene_case(np.random.default_rng(50), 50)
    for r in radii:
        print(f"  50 poses at {r:g} m: associate {per_call(lambda: associate(pts, r), 0.3, 1) * 1e3:9.1f} ms, "
              f"all-pose groups {associate(pts, r).repeated_all}")


if __name__ == "__main__":
    main()
