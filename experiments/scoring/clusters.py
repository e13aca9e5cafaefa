"""The association's Python path: canonical order, pairs, clusters and groups per radius.

:func:`prepare` puts the features of every pose in canonical order and finds the
cross-pose pairs up to the largest radius once; :func:`groups` and
:func:`group_sizes` then apply the rule of
:func:`gradedge.experiments.scoring.association.associate` at one radius, by listing
the candidates when they are few (:func:`_enumerate`, :func:`_greedy_listed`) or by
splitting the graph into clusters and searching each
(:func:`gradedge.experiments.scoring.cliques.solve`).

Canonical indices: a feature is its index in the canonical order (by coordinates;
input order only between exact duplicates), so nothing depends on input order.
"""

from __future__ import annotations

import numpy as np

from gradedge.experiments.scoring.cliques import solve

__all__ = ["Prepared", "dist", "prepare", "groups", "group_sizes"]


def dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # sqrt(dx² + dy² [+ dz²]), summed coordinate by coordinate in a fixed order, so
    # that d(a, b) == d(b, a) exactly ((−x)² == x² in floating point).
    dx = a[..., 0] - b[..., 0]
    total = dx * dx
    for c in range(1, a.shape[-1]):
        dc = a[..., c] - b[..., c]
        total = total + dc * dc
    return np.sqrt(total)


class Prepared:
    """Validated points in canonical order and their cross-pose pairs up to a radius.

    Attributes: ``n_poses``; ``counts`` (n_poses,) features per pose; ``xy`` (n, 2)
    positions (m), ``pose`` (n,) and ``local`` (n,) input indices, all in canonical
    order; ``a``, ``b`` (E,) canonical indices of each pair (``a < b``) and ``d`` (E,)
    its distance (m), sorted by ``(d, a, b)``, every cross-pose pair with
    ``d <= r_max``; ``lex`` the same pairs as ``(a, b, d, by_d)`` in ``(a, b)`` order,
    with ``by_d`` the permutation from that order to ``(d, a, b)``; ``listing_limit``
    and ``max_nodes`` the limits of the listing and of the search
    (``association.ENUMERATION_LIMIT`` and ``MAX_CANDIDATES`` when it was prepared).
    """

    __slots__ = ("n_poses", "counts", "xy", "pose", "local", "a", "b", "d", "lex", "r_max", "listing_limit",
                 "max_nodes", "_levels")

    def levels(self):
        """The listed candidates (:func:`_enumerate`), or ``None`` if too many; cached."""
        if self._levels is None:
            self._levels = _enumerate(self, min(self.listing_limit, self.max_nodes)) or False
        return self._levels or None

    def n_pairs(self, r: float) -> int:
        # Pairs are sorted by distance: those within r are a prefix.
        return int(np.searchsorted(self.d, r, side="right"))


def prepare(pts: list[np.ndarray], r_max: float, listing_limit: int, max_nodes: int) -> Prepared:
    """Canonical order and the sorted cross-pose pairs within ``r_max`` (m).

    ``listing_limit``: most candidate rows :func:`_enumerate` lists before leaving the
    radius to the search; ``max_nodes``: most search nodes per round of the search.
    """
    prep = Prepared()
    n_poses = len(pts)
    counts = np.array([len(p) for p in pts], dtype=np.int64)
    prep.n_poses, prep.counts = n_poses, counts
    prep.r_max, prep._levels = r_max, None
    prep.listing_limit, prep.max_nodes = listing_limit, max_nodes
    n = int(counts.sum())
    empty_i = np.zeros(0, dtype=np.int64)
    if n == 0:
        prep.xy, prep.pose, prep.local = np.zeros((0, pts[0].shape[1])), empty_i, empty_i
        prep.a, prep.b, prep.d = empty_i, empty_i, np.zeros(0)
        prep.lex = (empty_i, empty_i, np.zeros(0), empty_i)
        return prep
    xy = np.concatenate(pts, axis=0)
    pose = np.repeat(np.arange(n_poses), counts)
    local = np.concatenate([np.arange(c) for c in counts])

    # Canonical order of the features: by (x, y); input order only between exact
    # duplicates.  From here on a feature is its index in this order, and every
    # ordering below compares these indices, never input positions.
    order = np.lexsort((local, pose) + tuple(xy[:, c] for c in range(xy.shape[1] - 1, -1, -1)))
    xy, pose, local = xy[order], pose[order], local[order]
    prep.xy, prep.pose, prep.local = xy, pose, local

    # Cross-pose pairs within the radius.  The tree finds them with a little slack;
    # the exact test uses the same distance formula as the diameters.
    from scipy.spatial import cKDTree  # here, not at import: the compiled path and the CLI's start-up need no scipy

    pairs = cKDTree(xy).query_pairs(r_max * (1.0 + 1e-9) + 1e-12, output_type="ndarray")
    if pairs.size:
        pairs = np.sort(pairs, axis=1)
        d = dist(xy[pairs[:, 0]], xy[pairs[:, 1]])
        keep = (d <= r_max) & (pose[pairs[:, 0]] != pose[pairs[:, 1]])
        a, b, d = pairs[keep, 0].astype(np.int64), pairs[keep, 1].astype(np.int64), d[keep]
        # Two orders of the pairs: lexicographic (a, b), which :func:`_enumerate`
        # extends from, and (d, a, b), the greedy's order for pairs and the order in
        # which the search of :func:`gradedge.experiments.scoring.cliques.solve` adds edges.  Integer sorts, then a
        # stable one by distance: much cheaper than a lexsort with a float key.
        lex = np.argsort(a * n + b)
        a, b, d = a[lex], b[lex], d[lex]
        by_d = np.argsort(d, kind="stable")
        prep.lex = (a, b, d, by_d)
        prep.a, prep.b, prep.d = a[by_d], b[by_d], d[by_d]
    else:
        prep.a, prep.b, prep.d = empty_i, empty_i, np.zeros(0)
        prep.lex = (empty_i, empty_i, np.zeros(0), empty_i)
    return prep


#: Below this many live candidates :func:`_greedy_listed` walks them one by one.
_SEQUENTIAL_BELOW = 48


class _Levels:
    """Every candidate of every size within ``r_max``, for reuse at smaller radii.

    ``by_size[k]`` is ``(members, diam)``: ``members`` (q, k) int canonical indices,
    increasing along each row; ``diam`` (q,) float diameters (m); rows sorted by
    ``(diam, members)`` — the order of step 2 of the rule.  The candidates at a
    radius ``r <= r_max`` are those with ``diam <= r``: a prefix of each size.
    """

    __slots__ = ("by_size",)


def _enumerate(prep: Prepared, limit: int) -> _Levels | None:
    """List the candidates of ``prep`` size by size; ``None`` past ``limit`` rows.

    Apriori-style join, in array operations: two k-candidates that differ only in
    their last member, ``(P, u)`` and ``(P, w)`` with ``u < w``, make the
    (k+1)-candidate ``(P, u, w)`` exactly when ``u``–``w`` is a pair; every
    (k+1)-candidate arises once this way.  Its diameter is the largest of the two
    diameters and ``d(u, w)`` — the pair's own distance, so candidates and diameters
    are exactly the reference's.  Rows are kept in lexicographic order (siblings
    are then contiguous, and joining them in order keeps the next size
    lexicographic), so a stable sort by diameter gives step 2's order.
    """
    la, lb, ld, _ = prep.lex
    n = len(prep.pose)
    levels = _Levels()
    levels.by_size = {}
    if la.size == 0:
        return levels
    levels.by_size[2] = (np.stack([prep.a, prep.b], axis=1), prep.d)
    keys = la * n + lb  # increasing: the pairs are in (a, b) order
    members, diam = np.stack([la, lb], axis=1), ld
    total, k = members.shape[0], 2
    while k < prep.n_poses and members.shape[0] > 1:
        # Sibling groups: runs of rows with the same first k-1 members.
        q = members.shape[0]
        new_group = np.ones(q, dtype=bool)
        new_group[1:] = (members[1:, :-1] != members[:-1, :-1]).any(axis=1)
        starts = np.flatnonzero(new_group)
        ends = np.append(starts[1:], q)
        end_of_row = np.repeat(ends, ends - starts)
        cnt = end_of_row - np.arange(q) - 1  # later siblings of each row
        n_join = int(cnt.sum())
        if n_join == 0:
            break
        if total + n_join > limit:
            return None
        i = np.repeat(np.arange(q), cnt)
        j = np.arange(n_join) + np.repeat(np.arange(q) + 1 - (np.cumsum(cnt) - cnt), cnt)
        u, w = members[i, -1], members[j, -1]
        pos = np.searchsorted(keys, u * n + w)
        pos[pos == keys.size] = 0
        ok = keys[pos] == u * n + w
        i, j, pos = i[ok], j[ok], pos[ok]
        if i.size == 0:
            break
        members = np.concatenate([members[i], members[j, -1:]], axis=1)
        diam = np.maximum(np.maximum(diam[i], diam[j]), ld[pos])
        total += i.size
        k += 1
        s = np.argsort(diam, kind="stable")
        levels.by_size[k] = (members[s], diam[s])
    return levels


def _greedy_listed(levels: _Levels, r: float, n: int, want_members: bool):
    """The rule at radius ``r`` (m) on listed candidates of ``n`` features.

    Returns the accepted groups as ``(members, diameter)`` (sorted canonical indices)
    if ``want_members``, else ``(k, number of groups of size k)`` pairs.  Sizes from
    the largest down; within a size the candidates in step 2's order, each accepted
    if it shares no feature with one accepted before — the rule, literally.
    """
    used_b = bytearray(n)
    used = np.frombuffer(used_b, dtype=np.uint8)  # a view: both see every write
    counts, chosen = [], []
    for k in sorted(levels.by_size, reverse=True):
        members, diam = levels.by_size[k]
        q = int(np.searchsorted(diam, r, side="right"))
        if not q:
            continue
        # Candidates that meet a larger group can never be accepted: drop them in
        # one array operation.
        live = np.flatnonzero(~used[members[:q]].any(axis=1))
        acc = []
        # While many are left, rounds of the parallel form of the same greedy: a
        # live candidate that comes first (in step 2's order) among the live ones
        # at each of its features is accepted by the sequential rule too — all that
        # precede it and overlap it are already rejected — and accepting it rejects
        # those that overlap it.  Each round settles most of the candidates at once.
        while live.size > _SEQUENTIAL_BELOW:
            rows = members[live]
            first = np.full(n, q, dtype=np.int64)
            np.minimum.at(first, rows.ravel(), np.repeat(live, k))
            win = (first[rows] == live[:, None]).all(axis=1)
            used[rows[win].ravel()] = 1
            acc.extend(live[win].tolist())
            live = live[~used[rows].any(axis=1)]
        # The few left: the rule literally, in order.
        for t, row in zip(live.tolist(), members[live].tolist()):
            for v in row:
                if used_b[v]:
                    break
            else:
                for v in row:
                    used_b[v] = 1
                acc.append(t)
        if want_members:
            chosen.extend(zip(map(tuple, members[acc].tolist()), diam[acc].tolist()))
        else:
            counts.append((k, len(acc)))
    return chosen if want_members else counts


def _split(prep: Prepared, r: float):
    """Cluster structure of the graph at radius ``r`` (m), cheapest cases first.

    Returns ``(iso, comps)``.  ``iso`` (p,) int: indices, into the sorted pairs, of
    the pairs whose two features have no other pair (a cluster of two).  ``comps``:
    the other clusters as ``(verts, e_idx)`` — ``verts`` (m,) canonical indices,
    increasing; ``e_idx`` (e,) indices of their pairs in the sorted order — with
    ``m >= 3``, in increasing order of their smallest vertex.
    """
    e = prep.n_pairs(r)
    a, b = prep.a[:e], prep.b[:e]
    n = len(prep.pose)
    deg = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    lone = (deg[a] == 1) & (deg[b] == 1)
    iso = np.flatnonzero(lone)
    rest = np.flatnonzero(~lone)
    if rest.size == 0:
        return iso, []
    ra, rb = a[rest], b[rest]
    verts = np.unique(np.concatenate((ra, rb)))
    ia = np.searchsorted(verts, ra)
    ib = np.searchsorted(verts, rb)
    lab = _components(len(verts), ia, ib)
    # Group vertices and pairs by cluster; stable sorts keep the canonical order of
    # the vertices and the (d, a, b) order of the pairs within each cluster.
    v_order = np.argsort(lab, kind="stable")
    v_lab = lab[v_order]
    v_cut = np.flatnonzero(np.diff(v_lab)) + 1
    e_lab = lab[ia]
    e_order = np.argsort(e_lab, kind="stable")
    e_cut = np.flatnonzero(np.diff(e_lab[e_order])) + 1
    comps = list(zip(np.split(verts[v_order], v_cut), np.split(rest[e_order], e_cut)))
    return iso, comps


def _components(n: int, ia: np.ndarray, ib: np.ndarray) -> np.ndarray:
    """(n,) cluster label of each vertex of the graph with edges ``ia``–``ib``.

    The label is the smallest vertex index of the cluster.  Min-label propagation
    with pointer jumping, in array operations: a handful of passes for the short,
    chain-like clusters of a scan, and no per-call overhead of a sparse matrix.
    """
    lab = np.arange(n)
    while True:
        lo = np.minimum(lab[ia], lab[ib])
        new = lab.copy()
        np.minimum.at(new, ia, lo)
        np.minimum.at(new, ib, lo)
        # Pointer jumping: a label is a vertex of the same cluster with a smaller
        # index, so following it can only help.
        while True:
            nxt = new[new]
            if np.array_equal(nxt, new):
                break
            new = nxt
        if np.array_equal(new, lab):
            return lab
        lab = new


def groups(prep: Prepared, r: float) -> list[tuple[tuple[int, ...], float]]:
    """Every group at radius ``r`` as (sorted canonical members, diameter (m))."""
    levels = prep.levels()
    if levels is not None:
        return _greedy_listed(levels, r, len(prep.pose), True)
    iso, comps = _split(prep, r)
    a, b, d = prep.a, prep.b, prep.d
    out = [((x, y), dd) for x, y, dd in zip(a[iso].tolist(), b[iso].tolist(), d[iso].tolist())]
    for verts, e_idx in comps:
        m, e = len(verts), len(e_idx)
        if e == m * (m - 1) // 2:
            # Every two features paired: one group of all (the largest edge comes last).
            out.append((tuple(verts.tolist()), float(d[e_idx[-1]])))
        elif m == 3:
            # A chain of three: the tighter pair wins (first in (d, a, b) order).
            t = e_idx[0]
            out.append(((int(a[t]), int(b[t])), float(d[t])))
        else:
            ea = np.searchsorted(verts, a[e_idx])
            eb = np.searchsorted(verts, b[e_idx])
            for members, diam in solve(m, prep.pose[verts].tolist(), ea, eb, d[e_idx], prep.n_poses,
                                       prep.max_nodes):
                out.append((tuple(verts[list(members)].tolist()), diam))
    return out


def group_sizes(prep: Prepared, r: float) -> np.ndarray:
    """(g,) int sizes of the groups at radius ``r`` (m), in no particular order."""
    levels = prep.levels()
    if levels is not None:
        per_size = _greedy_listed(levels, r, len(prep.pose), False)
        ks = np.array([k for k, _ in per_size], dtype=np.int64)
        return np.repeat(ks, np.array([c for _, c in per_size], dtype=np.int64))
    iso, comps = _split(prep, r)
    sizes = [np.full(len(iso), 2, dtype=np.int64)]
    other = []
    for verts, e_idx in comps:
        m, e = len(verts), len(e_idx)
        if e == m * (m - 1) // 2:
            other.append(m)
        elif m == 3:
            other.append(2)
        else:
            ea = np.searchsorted(verts, prep.a[e_idx])
            eb = np.searchsorted(verts, prep.b[e_idx])
            other.extend(len(g) for g, _ in solve(m, prep.pose[verts].tolist(), ea, eb,
                                                   prep.d[e_idx], prep.n_poses, prep.max_nodes))
    sizes.append(np.array(other, dtype=np.int64))
    return np.concatenate(sizes)
