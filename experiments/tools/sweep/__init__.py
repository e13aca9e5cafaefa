"""``gradedge sweep``: grid, random and Optuna searches over config keys, run on Dask.

A sweep spec is a TOML file with one ``[sweep]`` table::

    [sweep]
    scene = "small"            # or log = "path/to/log"; or config = "base.toml" (scene/log override it)
    seeds = [0, 1]             # each parameter point runs once per seed (default: the base config's seed)
    set = ["experiment.chance_draws=50"]   # --set strings applied to the base config
    best = "ratio_gain_all"    # the metric that picks best.toml (any dotted key of metrics.json)
    direction = "maximize"     # or "minimize"

    [sweep.grid]               # every combination of the lists
    "detector.gate" = [6.0, 16.0]

    # or instead of [sweep.grid]:
    [sweep.random]             # n points drawn from default_rng(seed), one key after the other
    n = 20
    seed = 0
    "detector.gate" = {low = 4.0, high = 25.0, log = false}   # ints for both ends: an integer range
    "features.side" = ["near", "far"]                          # a list: one of the choices

    # or:
    [sweep.optuna]             # TPESampler(seed=seed); objective = mean over seeds
    n_trials = 20
    objective = "ratio_gain_all"
    direction = "maximize"
    seed = 0
    batch = 4                  # trials asked before the first is told (in flight at once)
    "detector.gate" = {low = 4.0, high = 25.0}

Swept keys are dotted config keys (``detector.gate``, ``ladar.noise.sigma0``,
``experiment.chance_draws``, ``detector.params.X``), quoted or written as nested
tables.  A *trial* is one parameter point at one seed: the base config with
``--set KEY=VALUE`` of each swept value and ``experiment.seed`` applied
(:func:`gradedge.experiments.config.apply_sets`, so values are typed and validated like the
TOML and a bad key fails before any work).  Its id is the first 12 hex digits of
the SHA-1 of its resolved config's TOML text.

Execution (:func:`runner.run_sweep`)
-----------------------------
Scans are simulated once per (scene, seed, ladar config): one *simulate* task per
such group, and one *trial* task per trial that takes the group's scans as a Dask
future.  Dask then runs the trial tasks of one group on every worker (the scans,
0.2–0.5 MB pickled per group for the shipped scenes, move once to each worker
that needs them), instead of one task per
group that would leave workers idle whenever there are fewer groups than workers
(the common case: a handful of seeds, many detector values).  A log sweep reads
the log in each trial (nothing is simulated).  With no client (``--workers 0``)
the same tasks run in this process, each group simulated once.

Each finished trial is appended to ``trials.csv`` at once (as futures complete),
its full metrics to ``metrics.jsonl``; a rerun into the same folder runs only the
trials whose id is not there, and recomputes a changed objective from the stored
metrics (:mod:`.folder`: the folder is locked while a sweep runs; ``--fresh``).  A
sweep has at most :data:`spec.MAX_TRIALS` trials, and every trial of a grid or random
sweep, and every scene, is checked before the first runs.  At the
end: ``summary.csv`` (mean, std and count over seeds per point), one plot per
headline metric, ``best.toml`` (a full config for ``gradedge repeatability
--config``), ``spec.toml`` and ``run.json``.

The ``objective`` column is the trial's value of the sweep's objective (``[sweep]
best`` or ``[sweep.optuna] objective``, default ``repeatability.headline.kappa``: the
per-feature protocol's headline κ); a ratio whose chance level no draw reached (``None``
in metrics.json) takes its 95 % lower bound ``<metric>_gt`` there, as
:mod:`benchmarks.gate` does.  The best point is one whose objective every seed has.

Optuna trials are asked and told by this process only, ``batch`` at a time: the
batch's trials run in parallel and are told in the order asked, so the sequence of
points depends on the sampler seed and ``batch`` alone, never on the workers or on
timing; a rerun replays the finished trials from ``trials.csv`` to the same state.
"""
