/* The counts of experiments.association.repeat_counts, compiled (optional).
 *
 * One call does what repeat_counts does after check_point_sets: the canonical order
 * of the features, the cross-pose pairs within the largest radius with their
 * distances, and at each radius the greedy of associate() (complete-linkage groups,
 * at most one feature per pose; for k = n_poses down to 2 the tightest k-cliques
 * first, by (diameter, sorted canonical members), each accepted unless it overlaps
 * one accepted before), returning only the number of groups of every size.
 *
 * Exactness.  The greedy is computed as in association._groups/_solve/_round, step for
 * step: the clusters of the graph of pairs within the radius (union-find; a cluster of
 * two is its pair, a complete one is one group, a chain of three gives its tighter
 * pair); in every other cluster, numbered in canonical order, the rounds k from the
 * number of poses it spans down to 3, each bounded first by the largest clique left
 * (a branch and bound on a greedy colouring, Tomita and Seki's MCQ) and run on the
 * (k-1)-core; in a round, pairs are added in (d, a, b) order, and for each pair of the
 * current distance the lexicographically first (k-2)-clique of common unused
 * neighbours is found (greedily when greed reaches it, else member by member with a
 * decision search that also refuses sets spanning too few poses); the smallest
 * candidate (as a sorted member tuple) is accepted, the overlapping ones searched
 * again, until none is left at that distance.  Vertices are the canonical indices
 * (order by x, y[, z], then pose, then index in the pose: the Python lexsort), so
 * ties break exactly as in Python.
 *
 * Floating point: a distance is sqrt(dx*dx + dy*dy [+ dz*dz]) with dx = x[a] - x[b]
 * (a < b canonical), summed in coordinate order — association._dist operation for
 * operation — and diameters are compared as doubles.  Build with -ffp-contract=off
 * and never -ffast-math (setup.py does).  The pair test is "computed distance <=
 * r_max"; the sweep along the coordinate of widest spread only skips pairs whose
 * difference in that coordinate alone exceeds r_max * (1 + 1e-9) + 1e-12, which no
 * pair within r_max can have, and the square root only where the sum of squares
 * exceeds r_max² * (1 + 1e-9), where it could not come out <= r_max.
 *
 * The search budget.  Search nodes (colourings) are counted exactly where
 * association._Budget counts them — per cluster and round, the clique bound and the
 * round's searches — so past `max_nodes` this returns the round k, and the module
 * raises the ValueError the Python path raises at the same point.  A point set too
 * large for the dense bitsets (MAX_POINTS) returns None: the Python path runs.
 *
 * Plain CPython C API, no numpy headers: the points come through the buffer protocol.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__FAST_MATH__)
#error "gradedge.experiments.scoring._assoc must not be compiled with -ffast-math: it mirrors numpy's float arithmetic"
#endif

typedef uint64_t word;

#if defined(_MSC_VER)
#include <intrin.h>
static inline int popc64(word x) { return (int)__popcnt64(x); }
static inline int ctz64(word x)
{
    unsigned long i;
    _BitScanForward64(&i, x);
    return (int)i;
}
#else
/* With -mpopcnt (setup.py, x86-64) the instruction.  Without it __builtin_popcountll
 * is a library call, and the portable SWAR count, inline, is faster. */
#ifdef __POPCNT__
#define popc64(x) __builtin_popcountll(x)
#else
static inline int popc64(word x)
{
    x = x - ((x >> 1) & 0x5555555555555555ULL);
    x = (x & 0x3333333333333333ULL) + ((x >> 2) & 0x3333333333333333ULL);
    x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0fULL;
    return (int)((x * 0x0101010101010101ULL) >> 56);
}
#endif
#define ctz64(x) __builtin_ctzll(x)
#endif

/* ---------------------------------------------------------------- canonical order */

/* The comparator of qsort below reads the coordinates through these; each thread
 * (run_core and the batch release the GIL) has its own. */
#if defined(_MSC_VER)
#define THREAD_LOCAL __declspec(thread)
#elif defined(__GNUC__) /* gcc and clang, also under -std=c99 (setup.py) */
#define THREAD_LOCAL __thread
#else
#define THREAD_LOCAL _Thread_local
#endif
static THREAD_LOCAL int g_dim;

/* A pair a < b (canonical) and its distance; arrays of pairs are in (d, a, b) order. */
typedef struct {
    double d;
    int a, b;
} Pair;

/* Records sorted by the bytes lo_byte .. 7 of an unsigned 64-bit key: LSD radix
 * sort, 8 bits a pass, stable; passes in which every key has the same digit are
 * skipped.  -1 if out of memory.  With lo_byte = 4 the order is by the high 32 bits
 * only; the callers then order each run of equal high bits by the full key. */
typedef struct {
    uint64_t key;
    int a, b;
} Rec;

static int radix_sort(Rec *r, Py_ssize_t e, int lo_byte)
{
    if (e < 2) return 0;
    Py_ssize_t (*hist)[256] = PyMem_RawCalloc(8, sizeof(*hist));
    Rec *tmp = PyMem_RawMalloc(sizeof(Rec) * (size_t)e);
    if (!hist || !tmp) {
        PyMem_RawFree(hist);
        PyMem_RawFree(tmp);
        return -1;
    }
    for (Py_ssize_t i = 0; i < e; i++)
        for (int p = lo_byte; p < 8; p++) hist[p][(r[i].key >> (8 * p)) & 255]++;
    Rec *src = r, *dst = tmp;
    for (int p = lo_byte; p < 8; p++) {
        Py_ssize_t *h = hist[p], sum = 0;
        if (h[(src[0].key >> (8 * p)) & 255] == e) continue; /* one digit for all */
        for (int v = 0; v < 256; v++) {
            Py_ssize_t c = h[v];
            h[v] = sum;
            sum += c;
        }
        for (Py_ssize_t i = 0; i < e; i++) dst[h[(src[i].key >> (8 * p)) & 255]++] = src[i];
        Rec *t = src;
        src = dst;
        dst = t;
    }
    if (src != r) memcpy(r, src, sizeof(Rec) * (size_t)e);
    PyMem_RawFree(hist);
    PyMem_RawFree(tmp);
    return 0;
}

/* Order each run of records with equal high 32 key bits by cmp (insertion sort for
 * short runs, qsort for long ones: exact ties can make long runs). */
static void sort_runs(Rec *r, Py_ssize_t e, int (*cmp)(const void *, const void *))
{
    for (Py_ssize_t i = 0; i < e;) {
        Py_ssize_t j = i + 1;
        while (j < e && (r[j].key >> 32) == (r[i].key >> 32)) j++;
        if (j - i > 32) {
            qsort(r + i, (size_t)(j - i), sizeof(Rec), cmp);
        } else {
            for (Py_ssize_t t = i + 1; t < j; t++) {
                Rec x = r[t];
                Py_ssize_t u = t - 1;
                while (u >= i && cmp(&r[u], &x) > 0) {
                    r[u + 1] = r[u];
                    u--;
                }
                r[u + 1] = x;
            }
        }
        i = j;
    }
}

/* (d, a, b) order of pair records (key = the bits of d >= +0.0, which order as d). */
static int cmp_pair_rec(const void *pa, const void *pb)
{
    const Rec *x = pa, *y = pb;
    if (x->key != y->key) return x->key < y->key ? -1 : 1;
    if (x->a != y->a) return x->a < y->a ? -1 : 1;
    return (x->b > y->b) - (x->b < y->b);
}

/* Canonical order of point records (a = input index): coordinates, then index. */
static THREAD_LOCAL const double *g_xin;

static int cmp_pt_rec(const void *pa, const void *pb)
{
    const Rec *x = pa, *y = pb;
    const double *u = g_xin + (Py_ssize_t)x->a * g_dim, *v = g_xin + (Py_ssize_t)y->a * g_dim;
    for (int c = 0; c < g_dim; c++) {
        if (u[c] < v[c]) return -1;
        if (u[c] > v[c]) return 1;
    }
    return (x->a > y->a) - (x->a < y->a);
}

/* A key whose unsigned order is the order of the double, -0.0 equal to +0.0 (as
 * numpy compares them). */
static inline uint64_t order_key(double x)
{
    uint64_t u;
    if (x == 0.0) x = 0.0;
    memcpy(&u, &x, sizeof u);
    return (u >> 63) ? ~u : (u | ((uint64_t)1 << 63));
}

/* ---------------------------------------------------------------- the search */

typedef struct {
    int n, W, levels;
    word *adj;          /* n * W: G_d in a round (the pairs added so far), else unused */
    word *adj_r;        /* n * W: G_r, every cross-pose pair within the current radius */
    word *avail;        /* W: the vertices a round may use (unused, and in its core) */
    word *scratch;      /* levels * W: one vertex set per recursion level */
    int *ord_v, *ord_c; /* levels * n: the colour order of each level's set */
    word *tmp_u, *tmp_q; /* W each: work sets of colour_order */
    word *tmp_ex;       /* W: the work set of spans */
    int *vpose;         /* n: the pose of each vertex */
    word *pmask;        /* n_poses * W: the vertices of each pose (of those in the cluster) */
    long long nodes, limit;
    int overflow;
} Search;

static inline int lowest(const word *p, int W)
{
    for (int i = 0; i < W; i++)
        if (p[i]) return i * 64 + ctz64(p[i]);
    return -1;
}

static inline int test_bit(const word *p, int v) { return (int)((p[v >> 6] >> (v & 63)) & 1u); }

/* One search node against the budget; 0 (and overflow set) past it. */
static inline int node(Search *s)
{
    if (++s->nodes > s->limit) {
        s->overflow = 1;
        return 0;
    }
    return 1;
}

/* Greedy sequential colouring of p (association._colour_order): each class takes the
 * lowest uncoloured vertex, then the lowest one adjacent to none in the class.  Writes
 * the vertices in class order with their class numbers (1, 2, ...) to the level's
 * ord_v / ord_c; returns how many. */
static int colour_order(Search *s, const word *adj, const word *p, int level)
{
    int W = s->W, m = 0, c = 0, uw = 0;
    int *ov = s->ord_v + (size_t)level * s->n, *oc = s->ord_c + (size_t)level * s->n;
    word *u = s->tmp_u, *q = s->tmp_q;
    memcpy(u, p, sizeof(word) * (size_t)W);
    for (;;) {
        while (uw < W && !u[uw]) uw++;
        if (uw == W) return m;
        c++;
        /* Words of u below uw are empty, so q below uw never matters. */
        memcpy(q + uw, u + uw, sizeof(word) * (size_t)(W - uw));
        int qw = uw;
        for (;;) {
            while (qw < W && !q[qw]) qw++;
            if (qw == W) break;
            int v = qw * 64 + ctz64(q[qw]);
            word bit = (word)1 << (v & 63);
            u[qw] &= ~bit;
            q[qw] &= ~bit;
            const word *av = adj + (size_t)v * W;
            for (int i = qw; i < W; i++) q[i] &= ~av[i];
            ov[m] = v;
            oc[m] = c;
            m++;
        }
    }
}

/* Whether the features of p come from at least need poses: the lowest vertex not of
 * a pose found so far, pose after pose.  ex[i] (i >= wi) holds the vertices of the
 * poses found, and wi only grows, so no word of ex is read before it is written. */
static int spans(Search *s, const word *p, int need)
{
    int W = s->W, wi = 0;
    word *ex = s->tmp_ex;
    for (int got = 0; got < need; got++) {
        if (got == 0) {
            while (wi < W && !p[wi]) wi++;
            if (wi == W) return 0;
            const word *m = s->pmask + (size_t)s->vpose[wi * 64 + ctz64(p[wi])] * W;
            for (int i = wi; i < W; i++) ex[i] = m[i];
        } else {
            while (wi < W && !(p[wi] & ~ex[wi])) wi++;
            if (wi == W) return 0;
            const word *m = s->pmask + (size_t)s->vpose[wi * 64 + ctz64(p[wi] & ~ex[wi])] * W;
            for (int i = wi; i < W; i++) ex[i] |= m[i];
        }
    }
    return 1;
}

/* Whether p (level `level`, destroyed) holds a need-clique of adj (association._exists):
 * refused at once when p's features come from fewer than need poses; else branch on
 * the vertices in reverse colour order, pruning when a vertex's class number (a bound
 * on a clique among it and the vertices before it) is below need. */
static int exists(Search *s, const word *adj, word *p, int need, int level)
{
    int W = s->W;
    if (need <= 0) return 1;
    if (need == 1) return lowest(p, W) >= 0;
    /* Features of one pose are never paired: a clique has one per pose at most. */
    if (!spans(s, p, need)) return 0;
    if (!node(s)) return 0;
    int m = colour_order(s, adj, p, level);
    const int *ov = s->ord_v + (size_t)level * s->n, *oc = s->ord_c + (size_t)level * s->n;
    word *q = s->scratch + (size_t)(level + 1) * W;
    for (int i = m - 1; i >= 0; i--) {
        if (oc[i] < need) return 0;
        int v = ov[i];
        const word *av = adj + (size_t)v * W;
        for (int t = 0; t < W; t++) q[t] = p[t] & av[t];
        if (exists(s, adj, q, need - 1, level + 1)) return 1;
        if (s->overflow) return 0;
        p[v >> 6] &= ~((word)1 << (v & 63));
    }
    return 0;
}

/* The size of the largest clique of adj in p (level `level`, destroyed) when it is at
 * most `upper` (association._clique_number): the branch and bound of Tomita and
 * Seki's MCQ on the colour order, stopping once a clique of `upper` or more vertices is
 * found (its size, then, is the result). */
static void expand(Search *s, const word *adj, word *p, int size, int level, int *best, int upper)
{
    int W = s->W;
    if (!node(s)) return;
    int m = colour_order(s, adj, p, level);
    const int *ov = s->ord_v + (size_t)level * s->n, *oc = s->ord_c + (size_t)level * s->n;
    word *q = s->scratch + (size_t)(level + 1) * W;
    for (int i = m - 1; i >= 0; i--) {
        if (size + oc[i] <= *best) return;
        int v = ov[i];
        const word *av = adj + (size_t)v * W;
        word any = 0;
        for (int t = 0; t < W; t++) {
            q[t] = p[t] & av[t];
            any |= q[t];
        }
        if (any) {
            expand(s, adj, q, size + 1, level + 1, best, upper);
            if (s->overflow) return;
        } else if (size + 1 > *best) {
            *best = size + 1;
        }
        if (*best >= upper) return;
        p[v >> 6] &= ~((word)1 << (v & 63));
    }
}

static int clique_number(Search *s, const word *adj, const word *p, int upper)
{
    int best = 0;
    word *t = s->scratch;
    memcpy(t, p, sizeof(word) * (size_t)s->W);
    if (lowest(t, s->W) >= 0 && upper > 0) expand(s, adj, t, 0, 0, &best, upper);
    return best;
}

/* The lexicographically first need-clique of adj inside p, if greed finds it
 * (association._greedy_first): the vertices of p in increasing order, each adjacent to
 * all taken so far; if that reaches need members they are the lexicographically first
 * need-clique.  Appends them to out and returns 1, else 0 (out untouched).  p is
 * not modified; uses the set g (W words). */
static int greedy_first(const Search *s, const word *adj, const word *p, int need, word *g, int *out, int *len)
{
    int W = s->W, got = 0, gw = 0;
    memcpy(g, p, sizeof(word) * (size_t)W);
    for (;;) {
        while (gw < W && !g[gw]) gw++;
        if (gw == W) return 0;
        int v = gw * 64 + ctz64(g[gw]);
        out[*len + got++] = v;
        if (got == need) {
            *len += got;
            return 1;
        }
        const word *av = adj + (size_t)v * W;
        g[gw] &= av[gw] & ~(((word)2 << (v & 63)) - 1);
        for (int i = gw + 1; i < W; i++) g[i] &= av[i];
    }
}

/* The lexicographically first need-clique (need >= 1) of adj inside p (level L,
 * destroyed; association._lex_first), its members appended to out in increasing
 * order; 1 if found, 0 if there is none or the budget ran out.  Each member is the
 * lowest vertex that still has a completion among the higher common neighbours:
 * found by greed where it can be, else decided by exists(). */
static int lex_first(Search *s, const word *adj, word *p, int need, int L, int *out, int *len)
{
    int W = s->W;
    word *q = s->scratch + (size_t)(L + 1) * W, *t = s->scratch + (size_t)(L + 2) * W;
    /* exists() would refuse p at once, before counting a node (and greed cannot
     * succeed): the usual failure, and the cheapest test, so first. */
    if (!spans(s, p, need)) return 0;
    if (greedy_first(s, adj, p, need, t, out, len)) return 1;
    memcpy(t, p, sizeof(word) * (size_t)W);
    if (!exists(s, adj, t, need, L + 2)) return 0;
    while (need > 1) {
        int found = 0;
        for (int wi = 0; wi < W && !found; wi++) {
            word bits = p[wi];
            while (bits) {
                int v = wi * 64 + ctz64(bits);
                bits &= bits - 1;
                const word *av = adj + (size_t)v * W;
                /* q = the neighbours of v in p above v */
                for (int i = 0; i < wi; i++) q[i] = 0;
                q[wi] = p[wi] & av[wi] & ~(((word)2 << (v & 63)) - 1);
                for (int i = wi + 1; i < W; i++) q[i] = p[i] & av[i];
                out[*len] = v;
                (*len)++;
                if (greedy_first(s, adj, q, need - 1, t, out, len)) return 1;
                (*len)--;
                memcpy(t, q, sizeof(word) * (size_t)W);
                if (exists(s, adj, t, need - 1, L + 2)) {
                    out[(*len)++] = v;
                    memcpy(p, q, sizeof(word) * (size_t)W);
                    need--;
                    found = 1;
                    break;
                }
                if (s->overflow) return 0;
            }
        }
        if (!found) return 0; /* not reached: exists() found one */
    }
    out[(*len)++] = lowest(p, W);
    return 1;
}

/* Smallest k-clique of G_d among the round's vertices containing the pair a-b,
 * sorted into out (k ints); 1 if found. */
static inline int seed(Search *s, int a, int b, int k, int *out)
{
    int W = s->W, need = k - 2;
    if (!(test_bit(s->avail, a) && test_bit(s->avail, b))) return 0;
    word *p = s->scratch;
    const word *aa = s->adj + (size_t)a * W, *ab = s->adj + (size_t)b * W;
    int cnt = 0;
    for (int i = 0; i < W; i++) {
        p[i] = aa[i] & ab[i] & s->avail[i];
        cnt += popc64(p[i]);
    }
    if (cnt < need) return 0;
    int len = 0;
    if (!lex_first(s, s->adj, p, need, 0, out, &len)) return 0;
    out[len++] = a;
    out[len++] = b;
    /* k is small: insertion sort */
    for (int i = 1; i < k; i++) {
        int x = out[i], j = i - 1;
        while (j >= 0 && out[j] > x) {
            out[j + 1] = out[j];
            j--;
        }
        out[j + 1] = x;
    }
    return 1;
}

/* The largest subset of p (in place) in which every vertex has >= need neighbours of
 * adj (association._peel). */
static void peel(const Search *s, const word *adj, word *p, int need)
{
    int W = s->W, changed = 1;
    while (changed) {
        changed = 0;
        for (int wi = 0; wi < W; wi++) {
            word bits = p[wi];
            while (bits) {
                int v = wi * 64 + ctz64(bits);
                bits &= bits - 1;
                const word *av = adj + (size_t)v * W;
                int deg = 0;
                for (int i = 0; i < W && deg < need; i++) deg += popc64(av[i] & p[i]);
                if (deg < need) {
                    p[wi] &= ~((word)1 << (v & 63));
                    changed = 1;
                }
            }
        }
    }
}

static int cmp_members(const int *x, const int *y, int k)
{
    for (int i = 0; i < k; i++)
        if (x[i] != y[i]) return x[i] < y[i] ? -1 : 1;
    return 0;
}

/* One round k over the pairs [0, e): accept k-cliques tightest first.  Appends each
 * accepted clique's diameter to diam_out (if not NULL) and its members to mem_out (if
 * not NULL); returns the number accepted, or -1 on budget overflow. */
static long long round_k(Search *s, const Pair *pr, Py_ssize_t e, int k, int *fmem, char *fvalid,
                         double *diam_out, int *mem_out)
{
    int W = s->W;
    memset(s->adj, 0, sizeof(word) * (size_t)s->n * W);
    long long acc = 0;
    Py_ssize_t i = 0;
    while (i < e) {
        double d = pr[i].d;
        if (i + 1 == e || pr[i + 1].d != d) {
            /* The common case, a distance of one pair: its candidate, if any, is the
             * only one at this distance and is accepted (the loop below, unrolled). */
            int a = pr[i].a, b = pr[i].b;
            i++;
            if (!(test_bit(s->avail, a) && test_bit(s->avail, b))) continue;
            s->adj[(size_t)a * W + (b >> 6)] |= (word)1 << (b & 63);
            s->adj[(size_t)b * W + (a >> 6)] |= (word)1 << (a & 63);
            if (!seed(s, a, b, k, fmem)) {
                if (s->overflow) return -1;
                continue;
            }
            for (int x = 0; x < k; x++) s->avail[fmem[x] >> 6] &= ~((word)1 << (fmem[x] & 63));
            if (diam_out) diam_out[acc] = d;
            if (mem_out) memcpy(mem_out + acc * k, fmem, sizeof(int) * k);
            acc++;
            continue;
        }
        Py_ssize_t j = i;
        while (j < e && pr[j].d == d) {
            /* A pair with a vertex outside the round's set can be left out: the search
             * never reads such a vertex's adjacency nor keeps one in a candidate set,
             * and vertices only leave the set within a round. */
            int a = pr[j].a, b = pr[j].b;
            if (test_bit(s->avail, a) && test_bit(s->avail, b)) {
                s->adj[(size_t)a * W + (b >> 6)] |= (word)1 << (b & 63);
                s->adj[(size_t)b * W + (a >> 6)] |= (word)1 << (a & 63);
            }
            j++;
        }
        Py_ssize_t g = j - i, n_found = 0;
        for (Py_ssize_t t = 0; t < g; t++) {
            fvalid[t] = (char)seed(s, pr[i + t].a, pr[i + t].b, k, fmem + t * k);
            if (s->overflow) return -1;
            n_found += fvalid[t];
        }
        while (n_found) {
            Py_ssize_t best = -1;
            for (Py_ssize_t t = 0; t < g; t++)
                if (fvalid[t] && (best < 0 || cmp_members(fmem + t * k, fmem + best * k, k) < 0)) best = t;
            fvalid[best] = 0;
            n_found--;
            const int *m = fmem + best * k;
            for (int x = 0; x < k; x++) s->avail[m[x] >> 6] &= ~((word)1 << (m[x] & 63));
            if (diam_out) diam_out[acc] = d;
            if (mem_out) memcpy(mem_out + acc * k, m, sizeof(int) * k);
            acc++;
            /* Candidates sharing a vertex are gone; search their pairs again. */
            for (Py_ssize_t t = 0; t < g; t++) {
                if (!fvalid[t]) continue;
                const int *c = fmem + t * k;
                int hit = 0;
                for (int x = 0; x < k && !hit; x++) hit = !test_bit(s->avail, c[x]);
                if (!hit) continue;
                fvalid[t] = (char)seed(s, pr[i + t].a, pr[i + t].b, k, fmem + t * k);
                if (s->overflow) return -1;
                if (!fvalid[t]) n_found--;
            }
        }
        i = j;
    }
    return acc;
}

/* ---------------------------------------------------------------- entry point */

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

#define MAX_POINTS 8192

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

/* core_run's statuses besides 0 and a round k > 0 past the search budget. */
enum { ST_NOMEM = -1, ST_TOOBIG = -2, ST_PYERR = -3 };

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

/* association._solve on one cluster of m >= 4 vertices numbered 0 .. m-1 in canonical
 * order, with its ec pairs cp in (d, a, b) order; k0 = min(n_poses, poses in the
 * cluster).  Counts the groups by size into cj and appends them (as the canonical
 * indices verts[...]) to gl unless NULL.  Returns 0; or the round k whose search passed
 * the budget (as association._Budget counts it: the clique bound and the round's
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
static int core_run(const double *xin, Py_ssize_t n_total, int dim, const Py_ssize_t *counts, int n_poses,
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
            /* association._dist sums the squares in coordinate order, x first: with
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
        /* Clusters of G_r (association._split): union-find, each root the smallest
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

/* The result of one point set from core_run's status and counts: a tuple per radius
 * of the group counts of sizes 2 .. n_poses; the round (int) past the budget; None
 * past MAX_POINTS; NULL with an exception set. */
static PyObject *counts_result(int status, const long long *cnt, int n_poses, Py_ssize_t n_r)
{
    if (status == ST_NOMEM) return PyErr_NoMemory();
    if (status == ST_PYERR) return NULL;
    if (status == ST_TOOBIG) return Py_NewRef(Py_None);
    if (status > 0) return PyLong_FromLong(status);
    PyObject *result = PyTuple_New(n_r);
    if (!result) return NULL;
    for (Py_ssize_t j = 0; j < n_r; j++) {
        PyObject *row = PyTuple_New(n_poses >= 2 ? n_poses - 1 : 0);
        if (!row) {
            Py_DECREF(result);
            return NULL;
        }
        for (int k = 2; k <= n_poses; k++) {
            PyObject *v = PyLong_FromLongLong(cnt[j * (n_poses + 1) + k]);
            if (!v) {
                Py_DECREF(row);
                Py_DECREF(result);
                return NULL;
            }
            PyTuple_SET_ITEM(row, k - 2, v);
        }
        PyTuple_SET_ITEM(result, j, row);
    }
    return result;
}

/* One point set: the counts (computed with the GIL released), or with want_groups
 * (canonical order as input indices, groups per radius) under the GIL. */
static PyObject *run_core(const double *xin, Py_ssize_t n_total, int dim, const Py_ssize_t *counts, int n_poses,
                          const double *radii, Py_ssize_t n_r, long long limit, int want_groups)
{
    long long *cnt = PyMem_RawCalloc((size_t)(n_r * (n_poses + 1) + 1), sizeof(long long));
    if (!cnt) return PyErr_NoMemory();
    if (!want_groups) {
        int status;
        Py_BEGIN_ALLOW_THREADS
        status = core_run(xin, n_total, dim, counts, n_poses, radii, n_r, limit, cnt, NULL, NULL);
        Py_END_ALLOW_THREADS
        PyObject *r = counts_result(status, cnt, n_poses, n_r);
        PyMem_RawFree(cnt);
        return r;
    }
    PyObject *result = NULL, *glists = PyTuple_New(n_r);
    int *order = PyMem_RawMalloc(sizeof(int) * (size_t)(n_total + 1));
    if (!glists || !order) {
        if (!PyErr_Occurred()) PyErr_NoMemory();
        goto out;
    }
    for (Py_ssize_t j = 0; j < n_r; j++) {
        PyObject *l = PyList_New(0);
        if (!l) goto out;
        PyTuple_SET_ITEM(glists, j, l);
    }
    int status = core_run(xin, n_total, dim, counts, n_poses, radii, n_r, limit, cnt, glists, order);
    if (status != 0) {
        result = counts_result(status, cnt, n_poses, n_r);
        goto out;
    }
    PyObject *ord = PyTuple_New(n_total);
    if (!ord) goto out;
    for (Py_ssize_t i = 0; i < n_total; i++) {
        PyObject *v = PyLong_FromLong(order[i]);
        if (!v) {
            Py_DECREF(ord);
            goto out;
        }
        PyTuple_SET_ITEM(ord, i, v);
    }
    result = Py_BuildValue("(NO)", ord, glists);
out:
    Py_XDECREF(glists);
    PyMem_RawFree(order);
    PyMem_RawFree(cnt);
    return result;
}

/* The arguments shared by the entry points: (xy, dim, counts, radii, max_nodes[, draws]).
 * Fills the C arrays (freed by the caller with PyMem_RawFree, the buffer released with
 * PyBuffer_Release) and checks that xy holds draws point sets of sum(counts) points. */
typedef struct {
    Py_buffer xb;
    int dim, n_poses;
    Py_ssize_t n, n_r, draws;
    Py_ssize_t *counts;
    double *radii;
    long long limit;
} Args;

static void free_args(Args *a)
{
    if (a->xb.obj) PyBuffer_Release(&a->xb);
    PyMem_RawFree(a->counts);
    PyMem_RawFree(a->radii);
}

static int parse_args(PyObject *args, const char *fmt, int batched, Args *a)
{
    PyObject *xy_o, *counts_o, *radii_o, *counts_f = NULL, *radii_f = NULL;
    memset(a, 0, sizeof *a);
    a->draws = 1;
    int ok = batched ? PyArg_ParseTuple(args, fmt, &xy_o, &a->dim, &counts_o, &radii_o, &a->limit, &a->draws)
                     : PyArg_ParseTuple(args, fmt, &xy_o, &a->dim, &counts_o, &radii_o, &a->limit);
    if (!ok) return -1;
    if (a->dim < 1 || a->dim > 3) {
        PyErr_SetString(PyExc_ValueError, "dim must be 1, 2 or 3");
        return -1;
    }
    if (a->draws < 0) {
        PyErr_SetString(PyExc_ValueError, "draws must be >= 0");
        return -1;
    }
    if (PyObject_GetBuffer(xy_o, &a->xb, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        a->xb.obj = NULL;
        return -1;
    }
    const char *f = a->xb.format ? a->xb.format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    if (a->xb.itemsize != 8 || f[0] != 'd' || f[1] != '\0') {
        PyErr_SetString(PyExc_ValueError, "xy must be a contiguous float64 buffer");
        goto fail;
    }
    counts_f = PySequence_Fast(counts_o, "counts must be a sequence of int");
    if (!counts_f) goto fail;
    radii_f = PySequence_Fast(radii_o, "radii must be a sequence of float");
    if (!radii_f) goto fail;
    a->n_poses = (int)PySequence_Fast_GET_SIZE(counts_f);
    a->n_r = PySequence_Fast_GET_SIZE(radii_f);
    a->counts = PyMem_RawMalloc(sizeof(Py_ssize_t) * (size_t)(a->n_poses + 1));
    a->radii = PyMem_RawMalloc(sizeof(double) * (size_t)(a->n_r + 1));
    if (!a->counts || !a->radii) {
        PyErr_NoMemory();
        goto fail;
    }
    Py_ssize_t per_draw = a->xb.len / 8 / a->dim / (a->draws ? a->draws : 1);
    for (int p = 0; p < a->n_poses; p++) {
        Py_ssize_t c = PyLong_AsSsize_t(PySequence_Fast_GET_ITEM(counts_f, p));
        if (c < 0 && PyErr_Occurred()) goto fail;
        if (c < 0 || a->n + c > per_draw) {
            PyErr_SetString(PyExc_ValueError, "counts do not match xy");
            goto fail;
        }
        a->counts[p] = c;
        a->n += c;
    }
    if ((Py_ssize_t)(a->n * a->dim * 8) * a->draws != a->xb.len) {
        PyErr_SetString(PyExc_ValueError, "counts do not match xy");
        goto fail;
    }
    for (Py_ssize_t j = 0; j < a->n_r; j++) {
        a->radii[j] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(radii_f, j));
        if (a->radii[j] == -1.0 && PyErr_Occurred()) goto fail;
        if (!(a->radii[j] > 0.0)) {
            PyErr_SetString(PyExc_ValueError, "radii must be > 0");
            goto fail;
        }
    }
    Py_DECREF(counts_f);
    Py_DECREF(radii_f);
    return 0;
fail:
    Py_XDECREF(counts_f);
    Py_XDECREF(radii_f);
    free_args(a);
    return -1;
}

static PyObject *run(PyObject *args, int want_groups)
{
    Args a;
    if (parse_args(args, want_groups ? "OiOOL:groups" : "OiOOL:repeat_counts", 0, &a) < 0) return NULL;
    PyObject *r = run_core(a.xb.buf, a.n, a.dim, a.counts, a.n_poses, a.radii, a.n_r, a.limit, want_groups);
    free_args(&a);
    return r;
}

static PyObject *assoc_repeat_counts(PyObject *self, PyObject *args) { return run(args, 0); }

static PyObject *assoc_groups(PyObject *self, PyObject *args) { return run(args, 1); }

/* repeat_counts over `draws` point sets of the same counts, stored one after the
 * other in xy: one call for all the chance draws of a baseline. */
static PyObject *assoc_repeat_counts_batch(PyObject *self, PyObject *args)
{
    Args a;
    if (parse_args(args, "OiOOLn:repeat_counts_batch", 1, &a) < 0) return NULL;
    Py_ssize_t stride = a.n_r * (a.n_poses + 1);
    long long *cnt = PyMem_RawCalloc((size_t)(a.draws * stride + 1), sizeof(long long));
    int *status = PyMem_RawCalloc((size_t)a.draws + 1, sizeof(int));
    PyObject *out = NULL;
    if (!cnt || !status) {
        PyErr_NoMemory();
        goto done;
    }
    /* Every draw with the GIL released: other threads may run batches meanwhile. */
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t d = 0; d < a.draws; d++) {
        const double *xin = (const double *)a.xb.buf + d * a.n * a.dim;
        status[d] = core_run(xin, a.n, a.dim, a.counts, a.n_poses, a.radii, a.n_r, a.limit, cnt + d * stride,
                             NULL, NULL);
        if (status[d] == ST_NOMEM) break;
    }
    Py_END_ALLOW_THREADS
    out = PyList_New(a.draws);
    for (Py_ssize_t d = 0; out && d < a.draws; d++) {
        PyObject *r = counts_result(status[d], cnt + d * stride, a.n_poses, a.n_r);
        if (!r) Py_CLEAR(out);
        else PyList_SET_ITEM(out, d, r);
    }
done:
    PyMem_RawFree(cnt);
    PyMem_RawFree(status);
    free_args(&a);
    return out;
}

static PyMethodDef assoc_methods[] = {
    {"repeat_counts", assoc_repeat_counts, METH_VARARGS,
     "repeat_counts(xy, dim, counts, radii, max_nodes) -> tuple per radius of the group counts "
     "of sizes 2 .. n_poses; or the round k (int) whose search passed max_nodes; or None when "
     "there are too many points (run the Python path).\n\n"
     "xy: contiguous float64 buffer of the concatenated (n_i, dim) points, pose by pose; "
     "counts: points per pose; radii: floats > 0."},
    {"repeat_counts_batch", assoc_repeat_counts_batch, METH_VARARGS,
     "repeat_counts_batch(xy, dim, counts, radii, max_nodes, draws) -> list of draws results of "
     "repeat_counts (a tuple per radius, an int past the budget, or None, for each draw).\n\n"
     "xy: the draws point sets of the same counts, one after the other."},
    {"groups", assoc_groups, METH_VARARGS,
     "groups(xy, dim, counts, radii, max_nodes) -> (order, groups); an int or None as for "
     "repeat_counts.\n\norder: the canonical order as input indices; groups: per radius, a list of "
     "(members, diameter), members the sorted canonical indices of an accepted group (in no "
     "particular order of groups)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef assoc_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "gradedge.experiments.scoring._assoc",
    .m_doc = "Compiled search of experiments.association (exact port): group counts and groups.",
    .m_size = -1,
    .m_methods = assoc_methods,
};

PyMODINIT_FUNC PyInit__assoc(void)
{
#if defined(__POPCNT__) && (defined(__GNUC__) || defined(__clang__))
    /* Built with -mpopcnt (setup.py): refuse a CPU without the instruction rather
     * than die of an illegal instruction; association.py then runs the Python path. */
    __builtin_cpu_init();
    if (!__builtin_cpu_supports("popcnt")) {
        PyErr_SetString(PyExc_ImportError, "gradedge.experiments.scoring._assoc was built with -mpopcnt, and this CPU has no "
                                           "POPCNT instruction: reinstall with GRADEDGE_NO_POPCNT=1 (and pip's --no-cache-dir) "
                                           "to build it without");
        return NULL;
    }
#endif
    return PyModule_Create(&assoc_module);
}
