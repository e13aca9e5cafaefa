/* One point set: canonical order, the cross-pose pairs, the clusters at every radius and
 * the greedy on each (see _assoc.h). */

#include "_assoc.h"

static Py_ssize_t upper_bound(const Pair *pr, Py_ssize_t e, double r)
{
    Py_ssize_t lo = 0, hi = e; /* first index with d > r */
    while (lo < hi) {
        Py_ssize_t mid = lo + (hi - lo) / 2;
        if (pr[mid].d <= r) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}


/* Append (members as a tuple of canonical indices, diameter) to list. */
static int append_group(PyObject *list, const int *m, int k, double d)
{
    PyObject *mem = PyTuple_New(k);
    if (!mem) return -1;
    for (int x = 0; x < k; x++) {
        PyObject *v = PyLong_FromLong(m[x]);
        if (!v) {
            Py_DECREF(mem);
            return -1;
        }
        PyTuple_SET_ITEM(mem, x, v);
    }
    PyObject *g = Py_BuildValue("(Nd)", mem, d);
    if (!g) return -1;
    int rc = PyList_Append(list, g);
    Py_DECREF(g);
    return rc;
}


/* A growable buffer of candidates: rows of `width` ints and a flag per row. */
typedef struct {
    int *mem;
    char *valid;
    size_t cap_mem, cap_rows;
} Buf;

static int buf_reserve(Buf *b, Py_ssize_t rows, int width)
{
    size_t need = (size_t)rows * (size_t)width;
    if (need > b->cap_mem) {
        int *m = PyMem_RawRealloc(b->mem, sizeof(int) * need);
        if (!m) return -1;
        b->mem = m;
        b->cap_mem = need;
    }
    if ((size_t)rows > b->cap_rows) {
        char *v = PyMem_RawRealloc(b->valid, (size_t)rows);
        if (!v) return -1;
        b->valid = v;
        b->cap_rows = (size_t)rows;
    }
    return 0;
}

/* cliques.solve on one cluster of m >= 4 vertices numbered 0 .. m-1 in canonical
 * order, with its ec pairs cp in (d, a, b) order; k0 = min(n_poses, poses in the
 * cluster).  Counts the groups by size into cj and appends them (as the canonical
 * indices verts[...]) to gl unless NULL.  Returns 0; or the round k whose search passed
 * the budget (as cliques._Budget counts it: the clique bound and the round's
 * searches); or ST_NOMEM; or ST_PYERR with an exception set. */
static int solve_cluster(Search *s, int m, const Pair *cp, Py_ssize_t ec, int k0, word *saved, word *core,
                         Buf *cand, double *gdiam, int *gmem, const int *verts, long long *cj, PyObject *gl)
{
    int W = (m + 63) / 64;
    /* Room for a candidate per pair of the longest run of equal distances (round_k),
     * sized for this cluster: all pairs of the input may share one distance. */
    Py_ssize_t gmax = 1;
    for (Py_ssize_t i = 0; i < ec;) {
        Py_ssize_t j = i;
        while (j < ec && cp[j].d == cp[i].d) j++;
        if (j - i > gmax) gmax = j - i;
        i = j;
    }
    if (buf_reserve(cand, gmax, k0 + 1) < 0) return ST_NOMEM;
    int *fmem = cand->mem;
    char *fvalid = cand->valid;
    s->n = m;
    s->W = W;
    memset(s->adj_r, 0, sizeof(word) * (size_t)m * W);
    for (Py_ssize_t t = 0; t < ec; t++) {
        int a = cp[t].a, b = cp[t].b;
        s->adj_r[(size_t)a * W + (b >> 6)] |= (word)1 << (b & 63);
        s->adj_r[(size_t)b * W + (a >> 6)] |= (word)1 << (a & 63);
    }
    memset(s->avail, 0, sizeof(word) * (size_t)W);
    for (int v = 0; v < m; v++) s->avail[v >> 6] |= (word)1 << (v & 63);
    for (int k = k0; k >= 3; k--) {
        int k_round = k;
        s->nodes = 0;
        s->overflow = 0;
        /* The largest clique left bounds the round: rounds above it accept nothing. */
        k = clique_number(s, s->adj_r, s->avail, k);
        if (s->overflow) return k_round;
        if (k < 3) break;
        memcpy(saved, s->avail, sizeof(word) * (size_t)W);
        peel(s, s->adj_r, s->avail, k - 1);
        memcpy(core, s->avail, sizeof(word) * (size_t)W);
        long long got = round_k(s, cp, ec, k, fmem, fvalid, gdiam, gmem);
        if (got < 0) return k_round;
        /* What the round used leaves the unused set; the rest of the core stays. */
        for (int i = 0; i < W; i++) s->avail[i] = saved[i] & ~(core[i] & ~s->avail[i]);
        cj[k] += got;
        for (long long t = 0; gl && t < got; t++) {
            for (int x = 0; x < k; x++) fmem[x] = verts[gmem[t * k + x]];
            if (append_group(gl, fmem, k, gdiam[t]) < 0) return ST_PYERR;
        }
    }
    /* k = 2: the pairs in (d, a, b) order, each accepted if both are unused. */
    for (Py_ssize_t t = 0; t < ec; t++) {
        int a = cp[t].a, b = cp[t].b;
        if (test_bit(s->avail, a) && test_bit(s->avail, b)) {
            s->avail[a >> 6] &= ~((word)1 << (a & 63));
            s->avail[b >> 6] &= ~((word)1 << (b & 63));
            cj[2]++;
            int g[2] = {verts[a], verts[b]};
            if (gl && append_group(gl, g, 2, cp[t].d) < 0) return ST_PYERR;
        }
    }
    return 0;
}

/* The whole computation for one point set: xin holds the n_total = sum(counts)
 * points of dim coordinates, pose by pose; radii (n_r of them) are > 0.  Adds the
 * number of groups of size k at radius j to cnt[j * (n_poses + 1) + k] (zeroed by the
 * caller).  With glists (a tuple of one list per radius) the groups are appended to
 * them and order (n_total ints) receives the canonical order as input indices; the
 * caller then holds the GIL.  Without, this touches no Python object and may run with
 * the GIL released.  Returns 0; the round k (> 0) whose search passed the budget;
 * ST_TOOBIG past MAX_POINTS (the Python path); ST_NOMEM; ST_PYERR (exception set). */
ASSOC_INTERNAL int core_run(const double *xin, Py_ssize_t n_total, int dim, const Py_ssize_t *counts, int n_poses,
                    const double *radii_in, Py_ssize_t n_r, long long limit, long long *cnt, PyObject *glists,
                    int *order)
{
    int status = 0;
    Rec *pts = NULL;
    double *X = NULL, *radii = NULL;
    int *P = NULL;
    Buf cand = {0};
    Pair *pr = NULL;
    Rec *recs = NULL, *sweep = NULL;
    double *SX = NULL;
    int *SP = NULL;
    word *saved = NULL, *core = NULL;
    int *comp = NULL;
    Pair *cpairs = NULL;
    Py_ssize_t *ps = NULL; /* per cluster: where its pairs end in cpairs */
    Search s = {0};
    int *gmem = NULL;
    double *gdiam = NULL;

    Py_ssize_t n = n_total;
    P = PyMem_RawMalloc(sizeof(int) * (size_t)(n_total + 1));
    radii = PyMem_RawMalloc(sizeof(double) * (size_t)(n_r + 1));
    if (!P || !radii) {
        status = ST_NOMEM;
        goto done;
    }
    for (int p = 0, i = 0; p < n_poses; p++)
        for (Py_ssize_t t = 0; t < counts[p]; t++) P[i++] = p;
    double r_max = 0.0;
    for (Py_ssize_t j = 0; j < n_r; j++) {
        radii[j] = radii_in[j];
        if (radii[j] > r_max) r_max = radii[j];
    }
    if (n > MAX_POINTS) {
        status = ST_TOOBIG; /* too large for dense bitsets: the Python path */
        goto done;
    }

    /* Canonical order. */
    pts = PyMem_RawMalloc(sizeof(Rec) * (size_t)(n + 1));
    X = PyMem_RawMalloc(sizeof(double) * (size_t)(n * dim + 1));
    int *P2 = PyMem_RawMalloc(sizeof(int) * (size_t)(n + 1));
    if (!pts || !X || !P2) {
        PyMem_RawFree(P2);
        status = ST_NOMEM;
        goto done;
    }
    /* By x (radix on the high 32 bits of an order-preserving key), then each run of
     * equal high bits by (x, y[, z], input index): numpy's lexsort in _prepare. */
    for (Py_ssize_t i = 0; i < n; i++) {
        pts[i].key = order_key(xin[i * dim]);
        pts[i].a = (int)i;
    }
    g_dim = dim;
    g_xin = xin;
    if (radix_sort(pts, n, 4) < 0) {
        PyMem_RawFree(P2);
        status = ST_NOMEM;
        goto done;
    }
    sort_runs(pts, n, cmp_pt_rec);
    for (Py_ssize_t i = 0; i < n; i++) {
        for (int c = 0; c < dim; c++) X[i * dim + c] = xin[(Py_ssize_t)pts[i].a * dim + c];
        P2[i] = P[pts[i].a];
    }
    PyMem_RawFree(P);
    P = P2;

    /* Cross-pose pairs within r_max, (d, a, b) order.  A sweep along the coordinate of
     * widest spread: a pair whose difference in one coordinate alone exceeds `bound`
     * is farther than r_max, whatever the rounding, so the sweep stops there. */
    int axis = 0;
    {
        double best = -1.0;
        for (int c = 0; c < dim; c++) {
            double lo = n ? X[c] : 0.0, hi = lo;
            for (Py_ssize_t i = 1; i < n; i++) {
                double v = X[i * dim + c];
                if (v < lo) lo = v;
                if (v > hi) hi = v;
            }
            if (hi - lo > best) {
                best = hi - lo;
                axis = c;
            }
        }
    }
    sweep = PyMem_RawMalloc(sizeof(Rec) * (size_t)(n + 1));
    if (!sweep) {
        status = ST_NOMEM;
        goto done;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        sweep[i].key = order_key(X[i * dim + axis]);
        sweep[i].a = (int)i;
    }
    if (axis != 0 && radix_sort(sweep, n, 0) < 0) { /* canonical order is by x already */
        status = ST_NOMEM;
        goto done;
    }
    Py_ssize_t cap = 1024, e_max = 0;
    recs = PyMem_RawMalloc(sizeof(Rec) * (size_t)cap);
    if (!recs) {
        status = ST_NOMEM;
        goto done;
    }
    double bound = r_max * (1.0 + 1e-9) + 1e-12;
    /* sqrt is correctly rounded and monotone: sqrt(total) <= r_max needs total <= r_max²
     * within a few ulps, so a larger total is skipped without the square root. */
    double total_max = (r_max * r_max) * (1.0 + 1e-9);
    /* The points in sweep order, contiguous (the inner loop reads them in turn):
     * coordinates with the swept one first, pose, canonical index. */
    SX = PyMem_RawMalloc(sizeof(double) * (size_t)(n * dim + 1));
    SP = PyMem_RawMalloc(sizeof(int) * (size_t)(2 * n + 1));
    if (!SX || !SP) {
        status = ST_NOMEM;
        goto done;
    }
    int *SI = SP + n;
    for (Py_ssize_t ii = 0; ii < n; ii++) {
        int i0 = sweep[ii].a;
        for (int c = 0; c < dim; c++) SX[ii * dim + c] = X[(Py_ssize_t)i0 * dim + (c == 0 ? axis : c == axis ? 0 : c)];
        SP[ii] = P[i0];
        SI[ii] = i0;
    }
    for (Py_ssize_t ii = 0; ii < n; ii++) {
        const double *xi = SX + ii * dim;
        double v0 = xi[0];
        int pi = SP[ii];
        for (Py_ssize_t jj = ii + 1; jj < n; jj++) {
            const double *xj = SX + jj * dim;
            double d0 = xj[0] - v0;
            if (d0 > bound) break;
            if (SP[jj] == pi) continue;
            /* clusters.dist sums the squares in coordinate order, x first: with
             * the swept coordinate moved to the front, put it back in its place.
             * (x[a] - x[b] and x[b] - x[a] have the same square, exactly.) */
            double total;
            if (dim == 2) {
                double d1 = xj[1] - xi[1];
                total = axis == 0 ? d0 * d0 + d1 * d1 : d1 * d1 + d0 * d0;
            } else {
                double sq[3];
                sq[axis] = d0 * d0;
                for (int c = 1; c < dim; c++) {
                    double dc = xj[c] - xi[c];
                    sq[c == axis ? 0 : c] = dc * dc;
                }
                total = sq[0];
                for (int c = 1; c < dim; c++) total = total + sq[c];
            }
            if (total > total_max) continue;
            double d = sqrt(total);
            if (!(d <= r_max)) continue;
            int i0 = SI[ii], j0 = SI[jj];
            int a = i0 < j0 ? i0 : j0, b = i0 < j0 ? j0 : i0;
            if (e_max == cap) {
                cap *= 2;
                Rec *nr = PyMem_RawRealloc(recs, sizeof(Rec) * (size_t)cap);
                if (!nr) {
                    status = ST_NOMEM;
                    goto done;
                }
                recs = nr;
            }
            memcpy(&recs[e_max].key, &d, sizeof d); /* d >= +0.0: its bits sort as it does */
            recs[e_max].a = a;
            recs[e_max].b = b;
            e_max++;
        }
    }
    if (radix_sort(recs, e_max, 4) < 0) {
        status = ST_NOMEM;
        goto done;
    }
    sort_runs(recs, e_max, cmp_pair_rec); /* full (d, a, b) order */
    pr = PyMem_RawMalloc(sizeof(Pair) * (size_t)(e_max + 1));
    if (!pr) {
        status = ST_NOMEM;
        goto done;
    }
    for (Py_ssize_t i = 0; i < e_max; i++) {
        memcpy(&pr[i].d, &recs[i].key, sizeof(double));
        pr[i].a = recs[i].a;
        pr[i].b = recs[i].b;
    }

    /* Search state, sized for the largest possible cluster (all n features). */
    int W = (int)((n + 63) / 64);
    if (W < 1) W = 1;
    s.levels = n_poses + 4; /* the deepest search: lex_first's exists at level 2, need <= n_poses - 2 */
    s.limit = limit;
    s.adj = PyMem_RawCalloc((size_t)(n + 1) * W, sizeof(word));
    s.adj_r = PyMem_RawCalloc((size_t)(n + 1) * W, sizeof(word));
    s.avail = PyMem_RawCalloc((size_t)W, sizeof(word));
    s.scratch = PyMem_RawCalloc((size_t)s.levels * W, sizeof(word));
    s.ord_v = PyMem_RawMalloc(sizeof(int) * (size_t)s.levels * (size_t)(n + 1));
    s.ord_c = PyMem_RawMalloc(sizeof(int) * (size_t)s.levels * (size_t)(n + 1));
    s.tmp_u = PyMem_RawCalloc((size_t)W, sizeof(word));
    s.tmp_q = PyMem_RawCalloc((size_t)W, sizeof(word));
    s.vpose = PyMem_RawCalloc((size_t)n + 1, sizeof(int));
    s.pmask = PyMem_RawCalloc((size_t)n_poses * W + 1, sizeof(word));
    s.tmp_ex = PyMem_RawCalloc((size_t)W, sizeof(word));
    saved = PyMem_RawCalloc((size_t)W, sizeof(word));
    core = PyMem_RawCalloc((size_t)W, sizeof(word));
    comp = PyMem_RawMalloc(sizeof(int) * (size_t)(5 * n + 2 + n_poses));
    cpairs = PyMem_RawMalloc(sizeof(Pair) * (size_t)(e_max + 1));
    ps = PyMem_RawMalloc(sizeof(Py_ssize_t) * (size_t)(n + 1));
    gmem = PyMem_RawMalloc(sizeof(int) * (size_t)(n + 1));
    gdiam = PyMem_RawMalloc(sizeof(double) * (size_t)(n / 2 + 1));
    if (!s.adj || !s.adj_r || !s.avail || !s.scratch || !s.ord_v || !s.ord_c || !s.tmp_u || !s.tmp_q || !saved
        || !s.vpose || !s.pmask || !s.tmp_ex
        || !core || !comp || !cpairs || !ps || !gmem || !gdiam) {
        status = ST_NOMEM;
        goto done;
    }
    /* comp holds: parent (n), the clusters' vertices in canonical order (n), the start
     * of each cluster's vertices (n + 1), each vertex's index in its cluster (n), a
     * fill count per cluster (n), poses seen (n_poses + 1). */
    int *parent = comp, *cverts = comp + n, *cstart = comp + 2 * n, *local = comp + 3 * n + 1,
        *fillc = comp + 4 * n + 1, *seen = comp + 5 * n + 1;
    for (int p = 0; p < n_poses; p++) seen[p] = 0;
    for (Py_ssize_t v = 0; v < n; v++) parent[v] = (int)v;
    Py_ssize_t e_prev = 0;
    for (Py_ssize_t j = 0; j < n_r; j++) {
        long long *cj = cnt + j * (n_poses + 1);
        PyObject *gl = glists ? PyTuple_GET_ITEM(glists, j) : NULL;
        Py_ssize_t e = upper_bound(pr, e_max, radii[j]);
        /* Clusters of G_r (clusters._split): union-find, each root the smallest
         * vertex of its cluster.  The radii's pairs are prefixes of one list, so a
         * radius larger than the one before adds its new pairs to that one's
         * clusters; after a smaller one they are built again. */
        if (e < e_prev) {
            for (Py_ssize_t v = 0; v < n; v++) parent[v] = (int)v;
            e_prev = 0;
        }
        for (Py_ssize_t t = e_prev; t < e; t++) {
            int x = pr[t].a, y = pr[t].b;
            while (parent[x] != x) x = parent[x] = parent[parent[x]];
            while (parent[y] != y) y = parent[y] = parent[parent[y]];
            if (x < y) parent[y] = x;
            else if (y < x) parent[x] = y;
        }
        e_prev = e;
        /* Vertices by cluster (counting sort by root: canonical order within each),
         * and each vertex's index within its cluster. */
        for (Py_ssize_t v = 0; v <= n; v++) cstart[v] = 0;
        for (Py_ssize_t v = 0; v < n; v++) {
            int x = (int)v;
            while (parent[x] != x) x = parent[x] = parent[parent[x]];
            parent[v] = x;
            cstart[x + 1]++;
            fillc[v] = 0;
        }
        for (Py_ssize_t v = 0; v < n; v++) cstart[v + 1] += cstart[v];
        for (Py_ssize_t v = 0; v < n; v++) {
            int root = parent[v], at = cstart[root] + fillc[root]++;
            cverts[at] = (int)v;
            local[v] = at - cstart[root];
        }
        /* Pairs by cluster (a stable counting sort by root, so each cluster's stay in
         * (d, a, b) order), in local indices; then the clusters in order of their
         * smallest vertex. */
        for (Py_ssize_t v = 0; v <= n; v++) ps[v] = 0;
        for (Py_ssize_t t = 0; t < e; t++) ps[parent[pr[t].a] + 1]++;
        for (Py_ssize_t v = 0; v < n; v++) ps[v + 1] += ps[v];
        for (Py_ssize_t t = 0; t < e; t++) {
            int root = parent[pr[t].a];
            Pair q = {pr[t].d, local[pr[t].a], local[pr[t].b]};
            cpairs[ps[root]++] = q;
        }
        /* ps[root] is now the end of the cluster's pairs, and the next cluster's start. */
        Py_ssize_t at = 0;
        for (Py_ssize_t c = 0; c < n; c++) {
            int m = cstart[c + 1] - cstart[c];
            if (m < 2) continue;
            Py_ssize_t end = ps[c], start = at;
            at = end;
            const int *verts = cverts + cstart[c];
            const Pair *cp = cpairs + start;
            Py_ssize_t ec = end - start;
            int g[2];
            if (m == 2 || (m == 3 && ec < 3)) {
                /* One pair, or a chain of three: the tighter pair. */
                cj[2]++;
                g[0] = verts[cp[0].a];
                g[1] = verts[cp[0].b];
                if (gl && append_group(gl, g, 2, cp[0].d) < 0) {
                    status = ST_PYERR;
                    goto done;
                }
                continue;
            }
            if (ec == (Py_ssize_t)m * (m - 1) / 2) { /* every two paired: one group of all */
                cj[m]++;
                if (gl && append_group(gl, verts, m, cp[ec - 1].d) < 0) {
                    status = ST_PYERR;
                    goto done;
                }
                continue;
            }
            /* The cluster's poses, and each one's vertices in local bits (seen[] is
             * zero between clusters). */
            int n_seen = 0, Wc = (m + 63) / 64;
            for (int x = 0; x < m; x++) {
                int pose = P[verts[x]];
                word *pm = s.pmask + (size_t)pose * Wc;
                if (!seen[pose]++) {
                    n_seen++;
                    memset(pm, 0, sizeof(word) * (size_t)Wc);
                }
                pm[x >> 6] |= (word)1 << (x & 63);
                s.vpose[x] = pose;
            }
            for (int x = 0; x < m; x++) seen[P[verts[x]]] = 0;
            int over = solve_cluster(&s, m, cp, ec, n_seen < n_poses ? n_seen : n_poses, saved, core, &cand, gdiam,
                                     gmem, verts, cj, gl);
            if (over) {
                status = over; /* > 0: past the budget in round `over` */
                goto done;
            }
        }
    }
    if (order)
        for (Py_ssize_t i = 0; i < n; i++) order[i] = pts[i].a;

done:
    PyMem_RawFree(pts);
    PyMem_RawFree(X);
    PyMem_RawFree(P);
    PyMem_RawFree(radii);
    PyMem_RawFree(pr);
    PyMem_RawFree(recs);
    PyMem_RawFree(sweep);
    PyMem_RawFree(SX);
    PyMem_RawFree(SP);
    PyMem_RawFree(cand.mem);
    PyMem_RawFree(cand.valid);
    PyMem_RawFree(s.adj);
    PyMem_RawFree(s.avail);
    PyMem_RawFree(s.scratch);
    PyMem_RawFree(s.adj_r);
    PyMem_RawFree(s.ord_v);
    PyMem_RawFree(s.ord_c);
    PyMem_RawFree(s.tmp_u);
    PyMem_RawFree(s.tmp_q);
    PyMem_RawFree(s.vpose);
    PyMem_RawFree(s.pmask);
    PyMem_RawFree(s.tmp_ex);
    PyMem_RawFree(saved);
    PyMem_RawFree(core);
    PyMem_RawFree(comp);
    PyMem_RawFree(cpairs);
    PyMem_RawFree(ps);
    PyMem_RawFree(gmem);
    PyMem_RawFree(gdiam);
    return status;
}
