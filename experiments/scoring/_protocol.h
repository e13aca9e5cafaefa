/* gradedge.experiments.scoring._protocol: the per-feature protocol's inner loops, compiled
 * (optional; setup.py builds it from PROTOCOL_SOURCES, protocol_fast.py calls it).
 *
 * The shared declarations of its sources:
 *   _protocol_core.c    suppression, the uniform draws' rows, the x-sorted selections, the
 *                       greedy one-to-one matching, a window's pairs, and a cell's draws
 *                       (without the GIL);
 *   _protocol_grid.c    the neighbour lists' grid in linear time (without the GIL);
 *   _protocol_module.c  the Python entry points (buffers, checks, results) and the module.
 *
 * Each entry point is an exact port of a function of gradedge.experiments.scoring.protocol
 * (or protocol_draws), which stays the reference:
 *   neighbours(points, dim, eps)                    _neighbour_lists: per sample, the samples
 *                                                   within eps (CSR, members ascending);
 *   suppress(order, starts, members, n, limit, out) suppress: greedy non-maximum suppression;
 *   uniform(cand, batch, starts, members, n, k,     protocol_draws.uniform_draws, its rows: each
 *           kept, count, opened)                    row of the batch read with repeats skipped and
 *                                                   suppressed; how many candidates the rows that
 *                                                   ran out leave open;
 *   uniform_more(..., opened, picks)                its continuations: those rows' open candidates
 *                                                   shuffled by Fisher-Yates with the picks;
 *   cell(...)                                       score_cell's pairs: the detector's selection
 *                                                   and, per chance draw, the uniform draw (its
 *                                                   features, from uniform) and the rotated draw
 *                                                   (its shift), each window matched pair by pair
 *                                                   as window_pairs and match_count do.
 *
 * No random number is drawn here: protocol_fast draws them with the numpy Generator, the
 * reference's calls in the reference's order (view by view: the uniform draws' batch, the
 * continuations of the rows that ran out, the rotated draws' shifts), and passes them in.
 *
 * Exactness.  A squared distance is (a - b)^2 summed over the coordinates in order, as
 * numpy's sum over a last axis of fewer than 8 entries does it (one after the other), and
 * compared "<= eps * eps" as in the reference; build with -ffp-contract=off and never
 * -ffast-math (setup.py; the sources refuse to compile under it).  Neighbour lists are the
 * reference's grid: samples whose cells floor(p / eps) differ by at most one in every
 * coordinate, and within eps.  The greedy matching takes the pairs within eps by (d2, index
 * in A, index in B), the reference's lexsort, each unless one of its two is used; a sweep
 * along one axis only skips pairs whose computed difference along it exceeds
 * eps * (1 + 1e-9), which no pair with d2 <= eps * eps can have (its squared difference
 * alone would round above eps * eps).  Points with a non-finite coordinate match nothing
 * (their d2 is NaN or inf) but are counted in |A| and |B|, as in the reference.
 *
 * Plain CPython C API, no numpy headers: arrays come through the buffer protocol.
 */
#ifndef GRADEDGE_PROTOCOL_H
#define GRADEDGE_PROTOCOL_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__FAST_MATH__)
#error "gradedge.experiments.scoring._protocol must not be compiled with -ffast-math: it mirrors numpy's arithmetic"
#endif

typedef int64_t i64;

/* Coordinates summed one after the other as numpy sums fewer than 8 (pairwise beyond). */
#define MAX_DIM 7
/* Neighbour lists look at the 3^dim cells around a sample: 3^(dim - 1) rows of the grid. */
#define MAX_GRID_DIM 3
#define MAX_GRID_ROWS 9

/* The squared distance of numpy's np.sum((a - b) ** 2, axis=-1), dim < 8. */
static inline double dist2(const double *a, const double *b, int dim)
{
    double s = 0.0;
    for (int c = 0; c < dim; c++) {
        double t = a[c] - b[c];
        s += t * t;
    }
    return s;
}

static inline int finite_point(const double *p, int dim)
{
    for (int c = 0; c < dim; c++)
        if (!isfinite(p[c])) return 0;
    return 1;
}

/* A feature of a selection, for the sweep: its coordinate along the sweep's axis, its
 * point, and its index (in the selection, then in A or B). */
typedef struct {
    double key;
    const double *p;
    int rank;
} Item;

typedef struct {
    double d2;
    int ra, rb;
} Edge;

/* One window (its P views concatenated) and the scratch of its matching. */
typedef struct {
    int P, dim, axis;         /* axis: the coordinate the sweep sorts by */
    double eps2, lim;         /* eps * eps; eps * (1 + 1e-9) */
    const double *pts;        /* every view's points, (off[P], dim) */
    const i64 *off;           /* P + 1: view v's samples are off[v] .. off[v + 1] */
    const unsigned char *vis; /* view v: its (P, n_v) visibility from P * off[v] */
    const unsigned char *cand;
    /* scratch */
    Item *a, *b;
    Edge *edges; /* grown as needed (PyMem_Raw: without the GIL); oom set if that failed */
    size_t cap_edges;
    int oom;
    int *rank_a, *rank_b;
    unsigned char *used_a, *used_b;
} Win;

/* The per-view arrays of one cell's loop (protocol_fast.cell_pairs has the layout). */
typedef struct {
    const i64 *sel, *sel_off; /* the detector's selections, sel_off (P + 1) */
    const double *placed;     /* their places, (sel_off[P], dim) */
    const i64 *uni_sel;       /* (draws, sel_off[P]): draw d's uniform features of view v from sel_off[v] */
    const i64 *uni_count;     /* (draws, P): how many */
    const i64 *shifts;        /* (draws, P): the rotated draws' shifts, 0 where none was drawn */
    Py_ssize_t draws;
    double *own, *uni, *rot;  /* (pairs, 3), (draws, pairs, 3), (draws, pairs, 3) */
    /* scratch: per view (K entries each) a rotated selection, the points and sorted items */
    int K;
    i64 *sel_r;
    double *xy;
    Item *sorted;
    i64 **selp;
    Item **sortp;
    int *kk, *ff;
} Cell;

/* One view's uniform draws (protocol_draws.uniform_draws): the batch's rows (draws, m) of positions
 * into cand, the neighbour lists, and what the rows keep. */
typedef struct {
    const i64 *cand;          /* the candidates' sample indices, ascending */
    i64 n_cand, k;            /* k >= 1 features a draw */
    const i64 *batch;         /* (draws, m), entries in [0, n_cand) */
    Py_ssize_t draws, m;
    const i64 *starts, *members;
    uint32_t *seen;           /* n_cand: row d's marks are d + 1; zero at the start */
    uint32_t *blocked;        /* the view's samples, likewise */
    i64 *kept, *count;        /* (draws, k), (draws,) */
} Rows;

Py_ssize_t suppress_core(const i64 *order, Py_ssize_t m, const i64 *starts, const i64 *members,
                         unsigned char *blocked, Py_ssize_t limit, i64 *kept);
void uniform_rows(const Rows *r, i64 *opened, i64 *open_);
int uniform_more(const Rows *r, const i64 *opened, const i64 *picks, Py_ssize_t n_picks, i64 *open_);
int csr_ok(const i64 *starts, Py_ssize_t n, const i64 *members, Py_ssize_t n_members);
void cell_run(Win *w, Cell *c);
/* _protocol_grid.c: the neighbour lists' grid */
typedef struct {
    uint64_t key; /* the sample's cell, one integer */
    i64 idx;      /* the sample */
} Keyed;

typedef struct {
    const double *pts;
    Py_ssize_t n;
    int dim, n_rows; /* n_rows: 3^(dim - 1) grid rows around a cell */
    double eps2;
    Keyed *kv;       /* the finite samples by cell */
    i64 *cell_of;    /* (n) each sample's cell (its rank among the occupied cells), -1 if not finite */
    i64 *ufirst;     /* (cells + 1) each occupied cell's first entry in kv */
    i64 *span;       /* (cells * n_rows * 2) each cell's grid rows: ranges of kv */
    i64 *starts;     /* (n + 1) the neighbour lists' starts */
} Grid;

int grid_build(const double *pts, Py_ssize_t n, int dim, double eps, Grid *g);
int grid_fill(const Grid *g, i64 *members);
void grid_free(Grid *g);

#endif
