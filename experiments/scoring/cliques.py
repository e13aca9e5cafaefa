"""The exact search of the association's greedy on one cluster: cliques, tightest first.

:func:`solve` is the greedy of :func:`gradedge.experiments.scoring.association.associate`
on one cluster of features, found without listing the candidates (a candidate is a
clique of the graph of pairs within the radius); its docstring says why it gives the
rule's groups.  Bitset branch and bound (Tomita and Seki's MCQ) on Python ints; the
compiled :mod:`gradedge.experiments.scoring._assoc` is the same search in C.

Every round counts the search nodes it visits and refuses (``ValueError``) past the
limit it is given (``association.MAX_CANDIDATES``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["solve", "budget_message"]


def solve(m, vpose, ea, eb, ed, n_poses, max_nodes):
    """The greedy of :func:`associate` on one cluster, without listing candidates.

    Parameters
    ----------
    m : int
        Vertices (features) of the cluster, numbered ``0 … m-1`` in canonical order.
    vpose : list of int
        Pose of each vertex.
    ea, eb : (e,) int arrays
        The cluster's pairs within the radius (``ea < eb``), sorted by ``(ed, ea, eb)``.
    ed : (e,) float array
        Their distances (m).
    n_poses : int
        Number of poses of the whole input.
    max_nodes : int
        Most search nodes one round may visit (``association.MAX_CANDIDATES``).

    Returns
    -------
    list of (tuple of int, float)
        Each accepted group as increasing vertex numbers and its diameter (m).

    Why this equals the rule
    ------------------------
    A candidate is a clique of the graph ``G_r`` of the pairs (features of one pose
    are never paired, so a clique has at most one feature per pose).  For one ``k``,
    "sort every candidate by (diameter, members) and accept each that is disjoint
    from those accepted" accepts exactly the smallest remaining candidate, again and
    again: each accepted candidate is the smallest one disjoint from all accepted
    before it.  So it is enough to find the smallest k-clique among the unused
    vertices, repeatedly — never to list all of them.

    The diameter of a clique is its longest pair, so the tightest k-clique appears
    first when pairs are added in increasing distance: processing the pairs in sorted
    order, with the graph ``G_d`` of the pairs up to distance ``d``, a k-clique with
    diameter ``d`` contains a pair ``(u, v)`` of length ``d`` and ``k - 2`` common
    neighbours of ``u`` and ``v`` in ``G_d`` forming a clique.  For each pair of the
    current distance, :func:`_round` finds the lexicographically first such clique
    (:func:`_lex_first`); the smallest over the pairs of equal distance is accepted,
    and the same distance is searched again until nothing is left at it.  Accepting
    only removes vertices, so a later candidate never has a smaller diameter, and
    one pass over the pairs in increasing distance does a whole round ``k``.  Cliques
    keep members in increasing vertex number = canonical index, so the tie-break is
    the reference's.

    Rounds that would accept nothing are not run: before each, the largest clique
    among the unused vertices (:func:`_clique_number`, an exact branch and bound) is
    found, up to ``k``; rounds above it are empty, so ``k`` drops to it at once.  A
    round then searches only the vertices with at least ``k - 1`` unused neighbours
    (:func:`_peel`, the ``(k-1)``-core).  Every search is a branch and bound on a
    greedy colouring (:func:`_exists`), exact for any cluster; its worst case is
    still exponential, so each round (its clique bound and its searches) counts the
    search nodes it visits and raises ``ValueError`` past ``max_nodes``.

    ``k = 2`` is the pairs in ``(d, a, b)`` order, each accepted if both are unused.
    """
    ea_l, eb_l, ed_l = ea.tolist(), eb.tolist(), ed.tolist()
    adj = [0] * m
    for a, b in zip(ea_l, eb_l):
        adj[a] |= 1 << b
        adj[b] |= 1 << a
    by_pose: dict[int, int] = {}
    for i, p in enumerate(vpose):
        by_pose[p] = by_pose.get(p, 0) | (1 << i)
    pose_masks = [by_pose[p] for p in sorted(by_pose)]
    avail = (1 << m) - 1
    chosen: list = []
    k = min(n_poses, len(pose_masks))
    while k >= 3:
        budget = _Budget(k, pose_masks, max_nodes)
        k = _clique_number(avail, adj, k, budget)
        if k < 3:
            break
        core = _peel(avail, adj, k - 1)
        left = _round(k, core, ea, eb, ed, chosen, budget)
        avail &= ~(core & ~left)  # what the round used; the rest of the core stays unused
        k -= 1
    # k = 2: the pairs in (d, a, b) order, each accepted if both features are unused.
    for a, b, d in zip(ea_l, eb_l, ed_l):
        if avail >> a & 1 and avail >> b & 1:
            avail &= ~((1 << a) | (1 << b))
            chosen.append(((a, b), d))
    return chosen


class _Budget:
    """Search nodes of one round of :func:`solve`, refused past ``limit``.

    Also carries the cluster's ``pose_masks`` (the vertices of each pose, in pose
    order), which the pose bound of :func:`_exists` reads.
    """

    __slots__ = ("k", "nodes", "limit", "pose_masks")

    def __init__(self, k: int, pose_masks: list, limit: int):
        self.k, self.nodes, self.limit, self.pose_masks = k, 0, limit, pose_masks

    def node(self) -> None:
        self.nodes += 1
        if self.nodes > self.limit:
            raise ValueError(budget_message(self.k, self.limit))


def budget_message(k: int, limit) -> str:
    """The ``ValueError`` message of a search for groups of up to ``k`` features that
    visited more than ``limit`` nodes in one cluster."""
    return (f"radius is too large for the feature density: the search for groups of up to {k} features in "
            f"one cluster visited more than {limit} search nodes")


def _bits(s: int) -> list[int]:
    """The set bits of ``s``, increasing."""
    out = []
    while s:
        low = s & -s
        out.append(low.bit_length() - 1)
        s ^= low
    return out


def _peel(s: int, adj: list, need: int) -> int:
    """The largest subset of ``s`` in which every vertex has ``>= need`` neighbours."""
    changed = True
    while changed:
        changed = False
        rest = s
        while rest:
            low = rest & -rest
            rest ^= low
            if (adj[low.bit_length() - 1] & s).bit_count() < need:
                s ^= low
                changed = True
    return s


def _colour_order(p: int, adj) -> list[tuple[int, int]]:
    """A greedy colouring of ``p``: ``(vertex, colour)`` pairs in colour order.

    Each colour class takes the lowest uncoloured vertex, then the lowest one adjacent
    to none in the class; colours are 1, 2, …  Vertices of one class are pairwise
    non-adjacent, so a clique among the vertices up to one of colour ``c`` (in this
    order) has at most ``c`` members: the bound of :func:`_exists` and
    :func:`_clique_number`.
    """
    order = []
    c = 0
    u = p
    while u:
        c += 1
        q = u
        while q:
            low = q & -q
            v = low.bit_length() - 1
            u ^= low
            q ^= low
            q &= ~adj[v]
            order.append((v, c))
    return order


def _exists(p: int, need: int, adj, budget: _Budget) -> bool:
    """Whether ``p`` holds a ``need``-clique of ``adj``.

    Branch and bound on the colour order (Tomita and Seki's MCQ, as a decision): the
    vertices are tried from the last colour down, each with its neighbours among the
    vertices before it, and the search stops at a vertex whose colour is below
    ``need``; and a set whose features come from fewer than ``need`` poses is refused
    before any colouring.
    """
    if need <= 0:
        return True
    if need == 1:
        return p != 0
    if p.bit_count() < need:
        return False
    # Features of one pose are never paired: a clique has one per pose at most.
    # Cheaper than the colouring, and it refutes most failing searches.
    seen = 0
    for mask in budget.pose_masks:
        if mask & p:
            seen += 1
            if seen >= need:
                break
    else:
        return False
    budget.node()
    order = _colour_order(p, adj)
    for i in range(len(order) - 1, -1, -1):
        v, c = order[i]
        if c < need:
            return False
        if _exists(p & adj[v], need - 1, adj, budget):
            return True
        p &= ~(1 << v)
    return False


def _clique_number(p: int, adj, upper: int, budget: _Budget) -> int:
    """The size of the largest clique of ``adj`` in ``p`` when it is at most ``upper``.

    MCQ's branch and bound, stopped as soon as a clique of ``upper`` or more vertices is
    found (the result is then that clique's size, which may exceed ``upper``).
    :func:`solve` passes an ``upper`` no clique can exceed: the poses of the cluster,
    then one less than the round just finished, which left no clique of its size.
    """
    best = 0

    def expand(p: int, size: int) -> bool:
        """Search p with ``size`` members chosen; True once ``upper`` is reached."""
        nonlocal best
        budget.node()
        order = _colour_order(p, adj)
        for i in range(len(order) - 1, -1, -1):
            v, c = order[i]
            if size + c <= best:
                return False
            q = p & adj[v]
            if q:
                if expand(q, size + 1):
                    return True
            elif size + 1 > best:
                best = size + 1
            if best >= upper:
                return True
            p &= ~(1 << v)
        return False

    if p and upper > 0:
        expand(p, 0)
    return best


def _greedy_first(p: int, need: int, adj) -> list[int] | None:
    """The lexicographically first ``need``-clique of ``adj`` in ``p``, if greed finds it.

    Takes the vertices of ``p`` in increasing order, each one adjacent to all taken so
    far.  If that reaches ``need`` members they are the lexicographically first
    ``need``-clique: the lowest vertex is its first member as soon as it has any
    completion (greed found one), and so on for each next member among the common
    neighbours above.  ``None`` when greed stops short (there may still be one).
    """
    out = []
    while p:
        low = p & -p
        v = low.bit_length() - 1
        out.append(v)
        if len(out) == need:
            return out
        p &= adj[v] & ~((low << 1) - 1)
    return None


def _lex_first(p: int, need: int, adj, budget: _Budget) -> list[int] | None:
    """The lexicographically first ``need``-clique (``need >= 1``) of ``adj`` in ``p``.

    Members increasing, or ``None``.  Each member is the lowest vertex that still has
    a completion among its common neighbours above it: found by greed
    (:func:`_greedy_first`, no search) where it can be, else decided by
    :func:`_exists`.
    """
    got = _greedy_first(p, need, adj)
    if got is not None:
        return got
    if not _exists(p, need, adj, budget):
        return None
    out = []
    while need > 1:
        rest = p
        while rest:
            low = rest & -rest
            rest ^= low
            v = low.bit_length() - 1
            q = p & adj[v] & ~((low << 1) - 1)
            got = _greedy_first(q, need - 1, adj)
            if got is not None:
                return out + [v] + got
            if _exists(q, need - 1, adj, budget):
                out.append(v)
                p, need = q, need - 1
                break
        else:  # not reached: _exists found one
            raise AssertionError("no clique where _exists found one")
    out.append((p & -p).bit_length() - 1)
    return out


def _round(k, core, ea, eb, ed, chosen, budget: _Budget) -> int:
    """One round ``k`` of :func:`solve`: accept k-cliques of ``core``, tightest first.

    Appends ``(members, diameter)`` to ``chosen``; returns the vertices of ``core``
    left unused.
    """
    in_core = np.zeros(int(core.bit_length()), dtype=bool)
    in_core[_bits(core)] = True
    inside = np.zeros(len(ea), dtype=bool)
    ok = (ea < in_core.size) & (eb < in_core.size)
    inside[ok] = in_core[ea[ok]] & in_core[eb[ok]]
    sel = np.flatnonzero(inside)
    A, B, D = ea[sel].tolist(), eb[sel].tolist(), ed[sel].tolist()

    adj_t = dict.fromkeys(_bits(core), 0)  # adjacency of G_d: the pairs added so far
    need = k - 2
    avail = core

    def seed(a, b):
        """Smallest k-clique of ``G_d`` among unused vertices containing pair a–b."""
        if not (avail >> a & 1 and avail >> b & 1):
            return None
        p = adj_t[a] & adj_t[b] & avail
        if p.bit_count() < need:
            return None
        sub = _lex_first(p, need, adj_t, budget)
        if sub is None:
            return None
        sub.extend((a, b))
        return tuple(sorted(sub))

    n_sel, i = len(D), 0
    while i < n_sel:
        d, j = D[i], i
        # All pairs of this distance join G_d before any is searched: a clique of
        # diameter d may need several of them.
        while j < n_sel and D[j] == d:
            a, b = A[j], B[j]
            adj_t[a] |= 1 << b
            adj_t[b] |= 1 << a
            j += 1
        found = {}
        for t in range(i, j):
            c = seed(A[t], B[t])
            if c is not None:
                found[t] = c
        while found:
            t = min(found, key=found.__getitem__)
            members = found.pop(t)
            bits = 0
            for v in members:
                bits |= 1 << v
            avail &= ~bits
            chosen.append((members, d))
            # Candidates that shared a vertex are gone; their pairs may still have
            # another clique at this distance.  Disjoint ones are still the smallest
            # for their pair (removing vertices creates no clique).
            for t2 in [t2 for t2, c in found.items() if any(bits >> v & 1 for v in c)]:
                del found[t2]
                c = seed(A[t2], B[t2])
                if c is not None:
                    found[t2] = c
        i = j
    return avail
