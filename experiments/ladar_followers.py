"""``[ladar]`` keys that follow from others, followed again when ``--set`` changes what they follow.

:func:`gradedge.experiments.config.apply_sets` calls :func:`follow_again` on a config's
``[ladar]`` table before it applies the ``--set`` values: a saved ``config.toml`` is
resolved (every key written out), so without it a key derived from another when the run
was made would stay at that value when the other is set anew.
"""

from __future__ import annotations

__all__ = ["LADAR_FOLLOWERS", "follow_again"]


#: ``[ladar]`` keys that follow from others when not given (:class:`gradedge.sim.LadarConfig`),
#: each with what it follows: the first sample's bearing the field of view (-fov/2), the beam
#: divergence the noise model (0 for "ideal", else 3 mrad), the sub-rays the divergence.
LADAR_FOLLOWERS = (("angle_min", ("fov",)), ("beam_divergence", ("noise",)), ("sub_rays", ("beam_divergence",)))


def follow_again(ladar: dict, keys: set, model_changed: bool) -> dict:
    """``ladar`` without the keys of :data:`LADAR_FOLLOWERS` that hold the value they would
    follow with and whose source ``--set`` changes (``keys``: the dotted keys set), unless
    set themselves: a resolved table (a saved ``config.toml``, a sweep's base) holds
    ``angle_min = -π`` for the default 360°, and ``--set ladar.fov_deg=180`` on it had kept
    that bearing (the rear half of the turn) where the same ``--set`` on the defaults gives
    -π/2.  A value of the table's own (one it would not follow with) stays."""
    def given(key):
        return f"ladar.{key}" in keys or f"ladar.{key}_deg" in keys

    changed = {source for _, sources in LADAR_FOLLOWERS for source in sources
               if (model_changed if source == "noise" else given(source))}
    if not changed:
        return ladar
    from gradedge.sim import LadarConfig  # ladar keys are set for simulated runs only

    def value(table, key):
        try:
            return getattr(LadarConfig.from_dict(table), key)
        except (ValueError, TypeError):  # the table's own error is reported when it is read whole
            return None

    out = dict(ladar)
    for follower, sources in LADAR_FOLLOWERS:
        own = {follower, f"{follower}_deg"}
        if given(follower) or not own & set(out) or not changed & set(sources):
            continue
        without = {k: v for k, v in out.items() if k not in own}
        now = value(out, follower)
        if now is not None and now == value(without, follower):
            out = without
            changed.add(follower)  # what follows from it follows again too
    return out
