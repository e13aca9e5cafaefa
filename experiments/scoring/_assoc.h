/* gradedge.experiments.scoring._assoc: the association's search, compiled (optional).
 *
 * The shared declarations of its sources (setup.py builds them as one extension):
 *   _assoc_order.c   canonical order and the sorts of points and pairs;
 *   _assoc_search.c  the clique search of one cluster (colourings, bounds, rounds);
 *   _assoc_core.c    one point set: pairs, clusters, the greedy at every radius;
 *   _assoc_module.c  the Python entry points (arguments, results, threads) and the module.
 *
 * What it computes: the counts of gradedge.experiments.scoring.association.repeat_counts
 * (and the groups of associate_radii).
 *
 * One call does what repeat_counts does after check_point_sets: the canonical order
 * of the features, the cross-pose pairs within the largest radius with their
 * distances, and at each radius the greedy of associate() (complete-linkage groups,
 * at most one feature per pose; for k = n_poses down to 2 the tightest k-cliques
 * first, by (diameter, sorted canonical members), each accepted unless it overlaps
 * one accepted before), returning only the number of groups of every size.
 *
 * Exactness.  The greedy is computed as in clusters.groups, cliques.solve and
 * cliques._round, step for step: the clusters of the graph of pairs within the radius
 * (union-find; a cluster of two is its pair, a complete one is one group, a chain of
 * three gives its tighter pair); in every other cluster, numbered in canonical order,
 * the rounds k from the number of poses it spans down to 3, each bounded first by the
 * largest clique left (a branch and bound on a greedy colouring, Tomita and Seki's
 * MCQ) and run on the (k-1)-core; in a round, pairs are added in (d, a, b) order, and
 * for each pair of the current distance the lexicographically first (k-2)-clique of
 * common unused neighbours is found (greedily when greed reaches it, else member by
 * member with a decision search that also refuses sets spanning too few poses); the
 * smallest candidate (as a sorted member tuple) is accepted, the overlapping ones
 * searched again, until none is left at that distance.  Vertices are the canonical
 * indices (order by x, y[, z], then pose, then index in the pose: the Python lexsort),
 * so ties break exactly as in Python.
 *
 * Floating point: a distance is sqrt(dx*dx + dy*dy [+ dz*dz]) with dx = x[a] - x[b]
 * (a < b canonical), summed in coordinate order — clusters.dist operation for
 * operation — and diameters are compared as doubles.  Build with -ffp-contract=off
 * and never -ffast-math (setup.py does).  The pair test is "computed distance <=
 * r_max"; the sweep along the coordinate of widest spread only skips pairs whose
 * difference in that coordinate alone exceeds r_max * (1 + 1e-9) + 1e-12, which no
 * pair within r_max can have, and the square root only where the sum of squares
 * exceeds r_max² * (1 + 1e-9), where it could not come out <= r_max.
 *
 * The search budget.  Search nodes (colourings) are counted exactly where
 * cliques._Budget counts them — per cluster and round, the clique bound and the
 * round's searches — so past `max_nodes` this returns the round k, and the module
 * raises the ValueError the Python path raises at the same point.  A point set too
 * large for the dense bitsets (MAX_POINTS) returns None: the Python path runs.
 *
 * Plain CPython C API, no numpy headers: the points come through the buffer protocol.
 */
#ifndef GRADEDGE_ASSOC_H
#define GRADEDGE_ASSOC_H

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


/* The comparator of qsort below reads the coordinates through these; each thread
 * (run_core and the batch release the GIL) has its own. */
#if defined(_MSC_VER)
#define THREAD_LOCAL __declspec(thread)
#elif defined(__GNUC__) /* gcc and clang, also under -std=c99 (setup.py) */
#define THREAD_LOCAL __thread
#else
#define THREAD_LOCAL _Thread_local
#endif

/* Not exported from the extension: the sources' shared functions are internal. */
#if defined(__GNUC__) && !defined(_WIN32)
#define ASSOC_INTERNAL __attribute__((visibility("hidden")))
#else
#define ASSOC_INTERNAL
#endif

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

/* A key whose unsigned order is the order of the double, -0.0 equal to +0.0 (as
 * numpy compares them). */
static inline uint64_t order_key(double x)
{
    uint64_t u;
    if (x == 0.0) x = 0.0;
    memcpy(&u, &x, sizeof u);
    return (u >> 63) ? ~u : (u | ((uint64_t)1 << 63));
}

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

static inline int test_bit(const word *p, int v) { return (int)((p[v >> 6] >> (v & 63)) & 1u); }

/* Most points of one point set the dense bitsets take (ST_TOOBIG past it: the Python path). */
#define MAX_POINTS 8192

/* core_run's statuses besides 0 and a round k > 0 past the search budget. */
enum { ST_NOMEM = -1, ST_TOOBIG = -2, ST_PYERR = -3 };

/* _assoc_order.c.  The comparator cmp_pt_rec reads the coordinates through g_xin and
 * g_dim, set by core_run; each thread (run_core and the batch release the GIL) has its own. */
extern ASSOC_INTERNAL THREAD_LOCAL int g_dim;
extern ASSOC_INTERNAL THREAD_LOCAL const double *g_xin;
ASSOC_INTERNAL int radix_sort(Rec *r, Py_ssize_t e, int lo_byte);
ASSOC_INTERNAL void sort_runs(Rec *r, Py_ssize_t e, int (*cmp)(const void *, const void *));
ASSOC_INTERNAL int cmp_pair_rec(const void *pa, const void *pb);
ASSOC_INTERNAL int cmp_pt_rec(const void *pa, const void *pb);

/* _assoc_search.c */
ASSOC_INTERNAL int clique_number(Search *s, const word *adj, const word *p, int upper);
ASSOC_INTERNAL void peel(const Search *s, const word *adj, word *p, int need);
ASSOC_INTERNAL long long round_k(Search *s, const Pair *pr, Py_ssize_t e, int k, int *fmem, char *fvalid,
                                 double *diam_out, int *mem_out);

/* _assoc_core.c */
ASSOC_INTERNAL int core_run(const double *xin, Py_ssize_t n_total, int dim, const Py_ssize_t *counts, int n_poses,
                            const double *radii_in, Py_ssize_t n_r, long long limit, long long *cnt, PyObject *glists,
                            int *order);

#endif
