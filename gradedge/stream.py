"""The stream protocol: :class:`Detector`, the one base class of every detector.

Every detector — the built-ins of :data:`gradedge.DETECTORS` and a detector of one's
own (docs/plugins.md) — is a :class:`Detector`.  The base class owns the stream:
the sample index, validity (REP 117 values, ``[range_min, range_max]``, variances
finite and > 0), the ``gap`` and ``resume`` events every detector reports the same
way, chunks (``update``, ``feed``) and whole scans with their per-sample traces
(``run``).  A subclass supplies the test of a run of consecutive valid samples, in
one of two forms:

The public protocol (a detector of one's own), checked at every sample:

``reset_track(self) -> None``
    Forget the current track.  Called at the start of every stream (from
    ``__init__`` and ``reset``) and after every invalid sample, so ``step`` only ever
    sees runs of consecutive valid samples.  ``__init__`` calls it: set the
    parameters it needs before calling ``super().__init__``.
``step(self, k, r, variance) -> (kind, trace)``
    One valid sample: index ``k`` (int, from the start of the stream), range ``r``
    (m, finite, within ``[range_min, range_max]``) and its variance (m², finite,
    > 0).  The first sample of each run only starts a track: it carries the run's
    ``resume`` event, and a feature reported there is an error.  Returns a pair:
    ``kind`` is None (no feature at this sample) or one of the class's
    :attr:`Detector.kinds`; ``trace`` is a :class:`~gradedge.events.Trace` of the
    test at this sample, or None where no test was made.  A bare ``None`` means
    ``(None, None)``.  The feature's ``Event.D`` is ``trace.D`` (None where there is
    no trace or it is NaN); a break kind (``gradient``, ``jump``) spans from the last
    valid sample to ``k``, a point kind (``corner``, ``line_end``, ``random``) is
    sample ``k`` alone (:data:`~gradedge.events.BREAK_KINDS`,
    :data:`~gradedge.events.POINT_KINDS`).

The internal form (the built-ins), unchecked: ``_reset_track()`` and ``_track(k, z,
var) -> (event, trace)``, event made by :meth:`Detector._feature`, trace
:data:`NO_GATE` or a plain tuple of the eight fields of
:class:`~gradedge.events.Trace` in its order (building the named tuple and storing it
as a row took a third to a half of the Python speed of ``range_jump`` and
``breakpoint``, a tenth of the gradient reference's).  The base class's
``_reset_track``/``_track`` are the public protocol's checked calls, so a subclass
overrides one pair or the other.

The constructor takes ``(angle_increment, gate=<default>, range_min=0.0,
range_max=inf, **params)``, all keywords with defaults except ``angle_increment``
(rad): the harness passes the scan's increment and limits, and a config's
``[detector]`` table the rest (``[detector.params]`` any other keyword).  ``gate``
must be a finite number > 0 (the threshold on the detector's own statistic).

Whole-scan detectors: :attr:`Detector.whole_scan` says whether a detector needs the
whole scan before it decides (``curvature``, ``split_merge``: the buffering
:class:`gradedge.baselines.ScanDetector`).  Such a detector returns only ``gap`` and
``resume`` events from ``update``/``feed``; its features come from ``end_scan()``,
which returns the scan's :class:`~gradedge.events.DetectionResult` and starts the
next scan.  The harness asks this attribute, and nothing else, whether to call it.

Compiled kernel: when the optional C extension :mod:`gradedge._kernel` is built, the
gradient, unscented and planar detectors run their ``update``/``feed``/``run`` in it
(``kernel="auto"``, the default): an exact port of their Python methods, with
bit-identical events and traces.  :data:`KERNEL` says which one ``"auto"`` picks:
``"c"`` or ``"python"`` (also ``"python"`` when the environment sets
``GRADEDGE_KERNEL=python``).  This module is the extension's one wrapper: a detector
attaches a compiled state with :meth:`Detector._attach_kernel`.
"""

from __future__ import annotations

import math
import os

import numpy as np

from gradedge.arrays import check_real, real_array, real_type
from gradedge.errors import GradedgeError, PluginError
from gradedge.events import BREAK_KINDS, FEATURE_KINDS, STREAM_KINDS, DetectionResult, Event, Trace

__all__ = ["Detector", "validate_config", "plugin_failure", "NO_GATE", "START", "TRACK", "KERNEL", "KERNELS", "KERNEL_BUILT",
           "feed_block", "KernelBlock"]

try:
    from gradedge import _kernel
except ImportError:  # built without a C compiler: the Python path is used
    _kernel = None

#: Whether the compiled :mod:`gradedge._kernel` is built (whichever :data:`KERNEL` runs).
KERNEL_BUILT = _kernel is not None
#: The kernels a detector can be asked for: ``kernel="auto"`` picks :data:`KERNEL`.
KERNELS = ("auto", "python", "c")
#: The kernel ``kernel="auto"`` uses: ``"c"`` when :mod:`gradedge._kernel` is built
#: (and ``GRADEDGE_KERNEL=python`` is not set), else ``"python"``.
KERNEL = "c" if _kernel is not None and os.environ.get("GRADEDGE_KERNEL", "auto") != "python" else "python"
#: Many compiled streams at once, without the GIL (``gradedge/_kernel_block.c``; None when
#: the kernel is not built): ``feed_block(states, ranges, variances)`` feeds row ``k`` of
#: the (rings, n) float64 blocks to ``states[k]`` (:attr:`Detector.compiled_state`) and
#: returns each row's events; ``KernelBlock(states, ranges, variances)`` is the same work
#: shared among the threads that call its ``share()``, the events from its ``run()``.
feed_block = _kernel.feed_block if _kernel is not None else None
KernelBlock = _kernel.Block if _kernel is not None else None

#: The trace of a sample that met no test (:class:`~gradedge.events.Trace`: phase 1 is
#: the Eq. 1 check of a track's third sample, 2 the gradient gate).
NO_GATE = Trace()
#: The phases of a trace row: a track's start-up check, the running gate.
START, TRACK = 1.0, 2.0


def validate_config(angle_increment, gate, range_min, range_max) -> tuple[float, float, float, float]:
    """Check the common detector parameters; return them as floats.

    Raises ``ValueError`` naming the parameter and what was expected.
    """
    values = {}
    for name, value in (("angle_increment", angle_increment), ("gate", gate),
                        ("range_min", range_min), ("range_max", range_max)):
        if isinstance(value, (bool, np.bool_)):  # float() would take True as 1 (a number's text, "9", is 9)
            raise ValueError(f"{name} must be a number, got {value!r}")
        try:
            values[name] = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name} must be a number, got {value!r}") from None
    gamma = values["angle_increment"]
    if not (0.0 < gamma < math.pi / 6):
        raise ValueError(f"angle_increment must be in (0, π/6) rad, got {angle_increment!r}")
    if not (math.isfinite(values["gate"]) and values["gate"] > 0.0):
        raise ValueError(f"gate must be a finite number > 0, got {gate!r}")
    if math.isnan(values["range_min"]) or values["range_min"] < 0.0 or math.isinf(values["range_min"]):
        raise ValueError(f"range_min must be a finite number >= 0, got {range_min!r}")
    if math.isnan(values["range_max"]) or not values["range_min"] < values["range_max"]:
        raise ValueError(f"range_max must be > range_min ({range_min!r}), got {range_max!r}")
    return gamma, values["gate"], values["range_min"], values["range_max"]


def plugin_failure(exc: BaseException) -> str:
    """What a plugin's exception says, its ``sys.exit(code)`` named as such (a plugin's
    exit is its failure, not the program's)."""
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}"


#: The types other than float and int whose samples :func:`_as_float` has checked once.
_REAL_TYPES: set = set()


def _as_float(x) -> float:
    """``float(x)``; an integer beyond the float range (``10**400``) is ±inf by its sign
    — an out-of-range, invalid sample — rather than an ``OverflowError``.  What is no
    real number (a bool, a string, a complex value: :func:`gradedge.arrays.is_real`)
    is a ``GradedgeError``, which :meth:`Detector._step` reports: ``float("5")`` would
    read a string as 5 m."""
    if type(x) is float:  # the samples of feed and run (tolist): no check to pay
        return x
    t = type(x)
    if t not in _REAL_TYPES and (not isinstance(x, (float, int)) or isinstance(x, bool)):  # np.float64 is a float
        check_real("a sample", x)
        if real_type(t):  # its verdict is its type's: asked once (as the compiled kernel does)
            _REAL_TYPES.add(t)
    try:
        return float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def _vector(name, value):
    arr = real_array(name, value)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


class Detector:
    """Base class of every stream detector, built-in or of one's own (see the module
    docstring for the protocol).

    Class attributes a subclass sets:

    name : str
        Its name in saved configs (``config()["detector"]``).
    kinds : tuple of str
        The feature kinds it reports, from :data:`~gradedge.events.FEATURE_KINDS`
        (default ``("gradient",)``; ``()`` for a detector that never fires).
    whole_scan : bool
        True for a detector that needs the whole scan before it decides, whose
        features come from ``end_scan()`` (default False: on-line, every feature
        returned by the ``update``/``feed`` call of its sample).

    It provides ``update(r, variance) -> Event | None`` (one sample), ``feed(ranges,
    variances) -> list[Event]`` (a chunk), ``run(ranges, variances) ->
    DetectionResult`` (a whole scan from a fresh stream, with traces), ``reset()`` and
    ``config()`` (override it to add parameters, ``{**super().config(), ...}``).
    """

    name = "plugin"
    #: The feature kinds (:data:`~gradedge.events.FEATURE_KINDS`) this detector reports.
    kinds: tuple = ("gradient",)
    #: Whether the features need the whole scan (they come from ``end_scan()``).
    whole_scan: bool = False
    #: The compiled state when this detector runs on :mod:`gradedge._kernel`, else None.
    _c = None
    #: The kernel this detector runs on: ``"python"`` or ``"c"``.
    kernel = "python"
    #: Methods a subclass must not override for the compiled kernel to stand in for it.
    _KERNEL_METHODS = ("reset", "update", "feed", "run", "_step", "_feature", "_reset_track", "_track")

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        kinds = cls.kinds
        bad = [k for k in kinds if k not in FEATURE_KINDS] if isinstance(kinds, (tuple, list)) else [kinds]
        if bad:
            raise PluginError(f"{cls.__module__}.{cls.__qualname__}.kinds must be a tuple of feature kinds from "
                              f"{', '.join(FEATURE_KINDS)}; got {cls.kinds!r}")
        if not isinstance(cls.whole_scan, bool):
            raise PluginError(f"{cls.__module__}.{cls.__qualname__}.whole_scan must be True or False; got "
                              f"{cls.whole_scan!r}")
        if cls.whole_scan and not callable(getattr(cls, "end_scan", None)):
            raise PluginError(f"{cls.__module__}.{cls.__qualname__} sets whole_scan = True but has no end_scan() "
                              f"to give its features")


    def __init__(self, angle_increment, gate=9.0, range_min=0.0, range_max=math.inf):
        self.angle_increment, self.gate, self.range_min, self.range_max = validate_config(
            angle_increment, gate, range_min, range_max
        )
        self._sqrt_gate = math.sqrt(self.gate)
        self.reset()

    def config(self) -> dict:
        """The parameters that define this detector, for saving with results."""
        return {"detector": self.name, "angle_increment": self.angle_increment, "gate": self.gate,
                "range_min": self.range_min, "range_max": self.range_max}

    # -- the compiled kernel ---------------------------------------------------------
    def _select_kernel(self, kernel, base) -> bool:
        """Whether to run on the compiled kernel: ``kernel`` is one of :data:`KERNELS`;
        ``base`` is the class whose methods the kernel ports."""
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
        if kernel == "python" or (kernel == "auto" and KERNEL == "python"):
            return False
        overridden = [m for m in base._KERNEL_METHODS if getattr(type(self), m) is not getattr(base, m)]
        if kernel == "auto":
            return not overridden
        if _kernel is None:
            raise ValueError("kernel='c' needs the compiled gradedge._kernel, which is not built")
        if overridden:
            raise ValueError(f"kernel='c' cannot run {type(self).__name__}: it overrides {', '.join(overridden)}")
        return True

    def _attach_kernel(self, *params) -> None:
        """Run this detector's stream on a compiled ``_kernel.Kernel(*params)`` (kind,
        c1, c2, gate, sqrt_gate, range_min, range_max[, update]); only after
        :meth:`_select_kernel` said so."""
        self._c = state = _kernel.Kernel(*params)
        self.kernel = "c"
        self.update = state.update  # the C method itself: no Python frame per sample
        self.reset()

    # -- the stream ------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the stream: the next sample is index 0."""
        self._k = 0
        self._prev_valid = False
        self._last = (None, None)
        self._reset_track()
        if self._c is not None:
            self._c.reset()

    @property
    def compiled_state(self):
        """The compiled stream (``_kernel.Kernel``) this detector runs on, or None (the
        Python path): what :data:`feed_block` takes."""
        return self._c

    @property
    def samples_seen(self) -> int:
        return self._k if self._c is None else self._c.samples_seen

    def update(self, range, variance) -> Event | None:
        """Take one sample (m, m²); return the event it caused, or None."""
        return self._step(range, variance)[0]

    def feed(self, ranges, variances) -> list[Event]:
        """Take a chunk of samples, (n,) each; return the events they caused, in order."""
        ranges, variances = _vector("ranges", ranges), _vector("variances", variances)
        if ranges.shape != variances.shape:
            raise ValueError(f"ranges and variances must have the same length, got {ranges.size} and {variances.size}")
        if self._c is not None:
            return self._c.feed(np.ascontiguousarray(ranges), np.ascontiguousarray(variances))
        events = []
        step = self._step
        for z, var in zip(ranges.tolist(), variances.tolist()):
            event = step(z, var)[0]
            if event is not None:
                events.append(event)
        return events

    def _step(self, z, var):
        try:
            z, var = _as_float(z), _as_float(var)
        except (TypeError, ValueError):
            raise ValueError(f"range and variance must be numbers, got {z!r} and {var!r}") from None
        k = self._k
        self._k += 1
        if not (self.range_min <= z <= self.range_max and z < math.inf and 0.0 < var < math.inf):
            # NaN fails every comparison, so this rejects it as well as ±inf.
            event = None
            if self._prev_valid:
                last_k, last_z = self._last
                event = Event(k, "gap", None, self.gate, z, last_k, last_z, None, None)
            self._prev_valid = False
            self._reset_track()
            return event, NO_GATE
        resume = None
        if not self._prev_valid and k > 0:
            resume = Event(k, "resume", None, self.gate, z, None, None, k, z)
        event, trace = self._track(k, z, var)
        self._prev_valid = True
        self._last = (k, z)
        return (event if event is not None else resume), trace

    def _feature(self, k, z, D, kind="gradient"):
        """The event of a feature at sample k: a break from the last valid sample to k."""
        last_k, last_z = self._last
        return Event(k, kind, D, self.gate, z, last_k, last_z, k, z)

    def run(self, ranges, variances) -> DetectionResult:
        """Feed a whole scan from a fresh stream and keep the per-sample traces."""
        ranges, variances = _vector("ranges", ranges), _vector("variances", variances)
        if ranges.shape != variances.shape:
            raise ValueError(f"ranges and variances must have the same length, got {ranges.size} and {variances.size}")
        self.reset()
        n = ranges.size
        if self._c is not None:
            cols = [np.empty(n) for _ in range(7)]
            phase = np.empty(n, dtype=np.int8)
            events = self._c.run(np.ascontiguousarray(ranges), np.ascontiguousarray(variances), *cols, phase)
            indices = np.array([e.index for e in events if e.kind not in STREAM_KINDS], dtype=np.int64)
            return DetectionResult(indices, events, *cols, phase=phase)
        trace = np.full((n, 8), np.nan)
        trace[:, 7] = 0.0
        events = []
        step = self._step
        for i, (z, var) in enumerate(zip(ranges.tolist(), variances.tolist())):
            event, row = step(z, var)
            if event is not None:
                events.append(event)
            if row is not NO_GATE:
                trace[i] = row
        if self.whole_scan:  # its features come at the end of the scan (once a 2-D run had none)
            events = sorted(events + self.end_scan_features(n), key=lambda e: e.index)  # stable: gap/resume first
        indices = np.array([e.index for e in events if e.kind not in STREAM_KINDS], dtype=np.int64)
        return DetectionResult(indices, events, *(trace[:, j].copy() for j in range(7)),
                               phase=trace[:, 7].astype(np.int8))

    def end_scan_features(self, n: int) -> list:
        """The feature events of ``end_scan()`` at the end of a whole scan of ``n``
        samples, checked: what is no scan's result, or a feature outside the scan or of a
        kind the class does not declare, is a :class:`PluginError` naming the detector
        (``run()`` and the ring streams' ``end_sweep`` both read them so)."""
        try:
            result = self.end_scan()
        except (Exception, SystemExit) as exc:
            raise PluginError(f"{self._where()} failed in end_scan(): {plugin_failure(exc)}") from exc
        if not isinstance(result, DetectionResult):
            raise PluginError(f"{self._where()}: end_scan() must return a gradedge.DetectionResult, got "
                              f"{type(result).__name__}")
        features = [e for e in result.events if isinstance(e, Event) and e.kind not in STREAM_KINDS]
        for e in features:
            if not (isinstance(e.index, (int, np.integer)) and 0 <= e.index < n) or e.kind not in self.kinds:
                raise PluginError(f"{self._where()}: end_scan() reported a {e.kind!r} feature at sample "
                                  f"{e.index!r}; expected a kind of {self.kinds!r} at a sample in [0, {n})")
        return features

    # -- the public protocol: a detector of one's own ----------------------------------
    def reset_track(self) -> None:
        """Forget the current track (start of a stream, after an invalid sample)."""
        raise NotImplementedError(f"{type(self).__qualname__} must implement reset_track()")

    def step(self, k: int, r: float, variance: float):
        """Test one valid sample; return ``(kind or None, Trace or None)``."""
        raise NotImplementedError(f"{type(self).__qualname__} must implement step(k, r, variance)")

    def _checked_trace(self, k: int, trace: Trace) -> Trace:
        """A plugin's trace as floats, or a PluginError naming the field and the sample.

        Every field is a number (NaN where the quantity does not exist); ``D`` and the
        variances are NaN or >= 0, ``lower <= upper`` where both exist, neither of them
        nor ``d_minus``/``d_plus`` is -inf or NaN-free garbage, and ``phase`` is 0, 1 or 2
        (no test, start-up, running)."""
        def bad(field, value, expected):
            return PluginError(f"{self._where()}: step() at sample {k} returned trace.{field} = {value!r}; "
                               f"expected {expected}")

        values = []
        for field, value in zip(Trace._fields[:7], trace[:7]):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise bad(field, value, "a number (NaN where it does not exist)")
            try:
                v = float(value)
            except OverflowError:  # an int beyond any float
                raise bad(field, value, "a number a float can hold") from None
            if v == -math.inf or (field in ("D", "s_minus", "s_plus") and v < 0.0) or \
                    (field == "lower" and v == math.inf):
                raise bad(field, value, "NaN or a number >= 0" if field in ("D", "s_minus", "s_plus") else
                          "NaN or a finite range (m)" if field == "lower" else "NaN or a range (m) above -inf")
            values.append(v)
        if values[1] > values[2]:
            raise bad("lower", trace.lower, f"at most trace.upper = {trace.upper!r}")
        phase = trace.phase
        # an integer, or an integral float such as this module's START and TRACK
        if isinstance(phase, bool) or not isinstance(phase, (int, float, np.integer, np.floating)) or \
                phase not in (0, 1, 2):
            raise bad("phase", phase, "0 (no test), 1 (start-up) or 2 (running)")
        return Trace(*values, int(phase))

    def _where(self) -> str:
        return f"detector {self.name!r} ({type(self).__module__}.{type(self).__qualname__})"

    def _reset_track(self):
        # reset_track() with its failures named (a built-in overrides this method)
        try:
            self.reset_track()
        except GradedgeError:
            raise
        except (Exception, SystemExit) as exc:  # a plugin's sys.exit() is its failure, not the program's exit
            raise PluginError(f"{self._where()} failed in reset_track(): {plugin_failure(exc)}") from exc

    def _track(self, k, z, var):
        # step() with its return value checked (a built-in overrides this method)
        try:
            out = self.step(k, z, var)
        except GradedgeError:
            raise
        except (Exception, SystemExit) as exc:
            raise PluginError(f"{self._where()} failed in step() at sample {k}: {plugin_failure(exc)}") from exc
        if out is None:
            return None, NO_GATE
        if not (isinstance(out, tuple) and len(out) == 2 and not isinstance(out, Trace)):
            raise PluginError(f"{self._where()}: step() at sample {k} returned {out!r}; expected "
                              f"(kind or None, Trace or None)")
        kind, trace = out
        if trace is None:
            trace = NO_GATE
        elif not isinstance(trace, Trace):
            raise PluginError(f"{self._where()}: step() at sample {k} returned the trace {trace!r}; expected a "
                              f"gradedge.Trace or None")
        else:
            trace = self._checked_trace(k, trace)
        if kind is None:
            return None, trace
        if kind not in self.kinds:
            raise PluginError(f"{self._where()}: step() at sample {k} returned the kind {kind!r}; expected None or "
                              f"one of its kinds {self.kinds!r}")
        if not self._prev_valid:
            # as for every built-in: the first sample of a run carries its resume event,
            # and there is no earlier sample of the run to tell a break from
            raise PluginError(f"{self._where()}: step() reported a {kind!r} feature at sample {k}, the first "
                              f"sample of a run; a feature needs an earlier valid sample of the same run")
        D = None if math.isnan(trace.D) else trace.D
        if kind in BREAK_KINDS:
            return self._feature(k, z, D, kind), trace
        return Event(k, kind, D, self.gate, z, k, z, k, z), trace
