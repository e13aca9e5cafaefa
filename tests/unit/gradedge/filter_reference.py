"""The reference stream of tests/unit/gradedge/test_filter_pinned.py: one sample through the
gradient and the planar filter from the pure functions of :mod:`gradedge.model` alone
(no detector class), as ``(state, trace_row, feature)``."""

import math

import numpy as np

from gradedge import model

#: The trace row of a sample that is not gated: seven NaNs and phase 0.
NO_GATE = (math.nan,) * 7 + (0.0,)


def eq1(d0, d1, gamma):
    """Eq. 1 and its gradient by the quotient rule; None where singular."""
    c1 = math.cos(gamma)
    num, den = d0 * d1, 2.0 * d0 * c1 - d1
    if not 0.0 < den * den < math.inf:
        return None
    f = num / den
    if not 0.0 < f < math.inf:
        return None
    return f, np.array([(d1 * den - num * 2.0 * c1) / den**2, (d0 * den + num) / den**2])


def valid(z, var, cfg):
    return cfg["range_min"] <= z <= cfg["range_max"] and z < math.inf and 0.0 < var < math.inf


def gradient_step(state, z, var, cfg):
    """One sample through the gradient filter, from the pure functions only.

    ``state = (minus, plus, start)``, each estimate an (x, P) pair of arrays or None;
    returns ``(state, trace_row, feature)``.
    """
    minus, plus, start = state
    gamma, gate, rmin, rmax = cfg["gamma"], cfg["gate"], cfg["range_min"], cfg["range_max"]
    if not valid(z, var, cfg):
        return (None, None, []), NO_GATE, False
    if minus is None:  # start-up: three samples, the third checked against Eq. 1
        if len(start) < 2:
            return (None, None, start + [(z, var)]), NO_GATE, False
        (z0, v0), (z1, v1) = start
        row = NO_GATE
        plane = eq1(z0, z1, gamma)
        if plane is not None:
            p, g = plane
            J = np.array([[0.0, 1.0], g])
            s = model.innovation_variance(J @ np.diag([v0, v1]) @ J.T, var)  # Eq. 10
            _, _, D, _ = model.innovation(z, p, p, s, s)
            D = float(D)
            if math.isfinite(D):
                half = math.sqrt(gate) * math.sqrt(s)
                row = (D, p - half, p + half, p, p, float(s), float(s), 1.0)
                if D > gate:
                    return (None, None, [(z, var)]), row, True
        est = (np.array([z0, z1, z]), np.diag([v0, v1, var]))
        return (est, est, []), row, False
    pred = {}
    for which, (x, P) in (("minus", minus), ("plus", plus)):
        xp, Pp = model.predict(which, x, P, gamma)
        pred[which] = (xp, Pp) if 0.0 < xp[2] < math.inf and np.all(np.isfinite(Pp)) else None
    pm, pp = pred["minus"], pred["plus"]
    nearer_rule = cfg["update"] == "nearer"
    if pm is None and pp is None:  # footnote 4, both singular: carry z in
        new_m = model.carry(*minus, z, var)
        new_p = new_m if nearer_rule else model.carry(*plus, z, var)
        return (new_m, new_p, []), (0.0, rmin, rmax, rmax, rmax, math.nan, math.nan, 2.0), False
    d_m = pm[0][2] if pm else math.inf
    d_p = pp[0][2] if pp else math.inf
    s_m = float(model.innovation_variance(pm[1], var)) if pm else math.nan  # Eq. 10
    s_p = float(model.innovation_variance(pp[1], var)) if pp else math.nan
    _, _, D, nearer = model.innovation(z, d_m, d_p, s_m, s_p)  # Eqs. 8–11
    D, nearer = float(D), int(nearer)
    (low, s_low), (high, s_high) = sorted([(d_m, s_m), (d_p, s_p)], key=lambda b: b[0])
    lower = low - math.sqrt(gate) * math.sqrt(s_low)
    upper = high + math.sqrt(gate) * math.sqrt(s_high) if math.isfinite(high) else rmax
    row = (D, lower, upper, d_m if pm else rmax, d_p if pp else rmax, s_m, s_p, 2.0)
    if not (math.isfinite(D) and math.isfinite(lower)):
        return (None, None, [(z, var)]), NO_GATE, False
    if D > gate:
        return (None, None, [(z, var)]), row, True
    if nearer_rule:
        new = model.ekf_update(*(pm if nearer == 0 else pp), z, var)
        return (new, new, []), row, False
    new_m = model.ekf_update(*pm, z, var) if pm else model.carry(*minus, z, var)
    new_p = model.ekf_update(*pp, z, var) if pp else model.carry(*plus, z, var)
    return (new_m, new_p, []), row, False


def planar_step(state, z, var, cfg):
    """One sample through the planar (Eq. 1) filter, from the pure functions only."""
    est, start = state
    gamma, gate, rmin, rmax = cfg["gamma"], cfg["gate"], cfg["range_min"], cfg["range_max"]
    if not valid(z, var, cfg):
        return (None, None), NO_GATE, False
    if est is None:
        if start is None:
            return (None, (z, var)), NO_GATE, False
        z0, v0 = start
        return ((np.array([z0, z]), np.diag([v0, var])), None), NO_GATE, False
    x, P = est
    plane = eq1(x[0], x[1], gamma)
    if plane is None:
        return (model.carry(x, P, z, var), None), (0.0, rmin, rmax, rmax, rmax, math.nan, math.nan, 2.0), False
    f, g = plane
    J = np.array([[0.0, 1.0], g])
    xp, Pp = np.array([x[1], f]), J @ P @ J.T  # Eqs. 6–7 with Eq. 1
    s = float(model.innovation_variance(Pp, var))  # Eq. 10
    _, _, D, _ = model.innovation(z, f, f, s, s)  # one prediction: v = |z − f|
    D = float(D)
    half = math.sqrt(gate) * math.sqrt(s)
    row = (D, f - half, f + half, f, f, s, s, 2.0)
    if not math.isfinite(D):
        return (None, (z, var)), NO_GATE, False
    if D > gate:
        return (None, (z, var)), row, True
    return (model.ekf_update(xp, Pp, z, var), None), row, False
