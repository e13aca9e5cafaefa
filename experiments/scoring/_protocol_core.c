/* Suppression, the uniform draws' rows, matching, a window's pairs and a cell's draws (see _protocol.h). */

#include "_protocol.h"

/* suppress() of the reference: of order (m sample indices) keep each one not blocked by
 * one kept before it, until limit are kept (limit < 0: all); each kept one blocks its
 * members[starts[s]:starts[s + 1]].  blocked (n bytes) must be zero.  Returns the count. */
Py_ssize_t suppress_core(const i64 *order, Py_ssize_t m, const i64 *starts, const i64 *members,
                         unsigned char *blocked, Py_ssize_t limit, i64 *kept)
{
    Py_ssize_t k = 0;
    for (Py_ssize_t t = 0; t < m; t++) {
        i64 idx = order[t];
        if (blocked[idx]) continue;
        kept[k++] = idx;
        if (limit >= 0 && k >= limit) break;
        for (i64 q = starts[idx]; q < starts[idx + 1]; q++) blocked[members[q]] = 1;
    }
    return k;
}

/* ------------------------------------------------------ the uniform draws */

/* seen and blocked hold the number of the row that set them (d + 1): a row sees only its
 * own marks, and none needs clearing (a row's kept features block tens of samples each). */
#define MARK(d) ((uint32_t)(d) + 1u)

/* Keeps sample idx of draw d (nk kept so far in out) unless it is blocked, as
 * suppress_core does (it blocks its neighbours only below the limit); returns the new count. */
static inline i64 keep(const Rows *r, Py_ssize_t d, i64 *out, i64 nk, i64 idx)
{
    if (r->blocked[idx] == MARK(d)) return nk;
    out[nk++] = idx;
    if (nk < r->k)
        for (i64 q = r->starts[idx]; q < r->starts[idx + 1]; q++) r->blocked[r->members[q]] = MARK(d);
    return nk;
}

/* Row d of the batch read in order, repeats skipped, until k are kept: returns how many
 * it kept (seen and blocked marked for it). */
static i64 read_row(const Rows *r, Py_ssize_t d)
{
    const i64 *row = r->batch + d * r->m;
    i64 *out = r->kept + d * r->k, n = 0;
    for (Py_ssize_t t = 0; t < r->m && n < r->k; t++) {
        i64 q = row[t];
        if (r->seen[q] == MARK(d)) continue; /* a repeat: the order has it already */
        r->seen[q] = MARK(d);
        n = keep(r, d, out, n, r->cand[q]);
    }
    return n;
}

/* The candidates row d leaves open (never named, not blocked), ascending, into open_;
 * returns their number. */
static i64 open_after_row(const Rows *r, Py_ssize_t d, i64 *open_)
{
    i64 f = 0;
    for (i64 q = 0; q < r->n_cand; q++)
        if (r->seen[q] != MARK(d) && r->blocked[r->cand[q]] != MARK(d)) open_[f++] = r->cand[q];
    return f;
}

/* protocol_draws.uniform_draws' rows: each row's kept features and count; opened[d] the number
 * of candidates a row that ran out short of k leaves open (0 for the others); open_ is
 * scratch of n_cand. */
void uniform_rows(const Rows *r, i64 *opened, i64 *open_)
{
    for (Py_ssize_t d = 0; d < r->draws; d++) {
        i64 nk = read_row(r, d);
        r->count[d] = nk;
        opened[d] = nk < r->k ? open_after_row(r, d, open_) : 0;
    }
}

/* protocol_draws.uniform_draws' continuations: each row with opened[d] > 0, in draw order, read
 * again, its open candidates shuffled by Durstenfeld's Fisher-Yates with the next
 * opened[d] - 1 picks (pick for position i: a swap partner in [0, i], i from the last
 * down), and suppression going on through them.  Returns 0, or -1 if the picks do not fit
 * (a count or a pick out of range).  seen and blocked must be zero (a fresh call's). */
int uniform_more(const Rows *r, const i64 *opened, const i64 *picks, Py_ssize_t n_picks, i64 *open_)
{
    Py_ssize_t p = 0;
    for (Py_ssize_t d = 0; d < r->draws; d++) {
        if (opened[d] <= 0) continue;
        i64 nk = read_row(r, d), *out = r->kept + d * r->k;
        i64 f = open_after_row(r, d, open_);
        if (f != opened[d] || p + f - 1 > n_picks) return -1;
        for (i64 i = f - 1; i > 0; i--) {
            i64 j = picks[p++], x = open_[i];
            if (j < 0 || j > i) return -1;
            open_[i] = open_[j], open_[j] = x;
        }
        for (i64 i = 0; i < f && nk < r->k; i++) nk = keep(r, d, out, nk, open_[i]);
        r->count[d] = nk;
    }
    return p == n_picks ? 0 : -1;
}

/* Whether starts (n + 1, from starts[0]) and the members they name lie in range. */
int csr_ok(const i64 *starts, Py_ssize_t n, const i64 *members, Py_ssize_t n_members)
{
    if (starts[0] < 0 || starts[n] > n_members) return 0;
    for (Py_ssize_t s = 0; s < n; s++)
        if (starts[s + 1] < starts[s]) return 0;
    for (i64 q = starts[0]; q < starts[n]; q++)
        if (members[q] < 0 || members[q] >= n) return 0;
    return 1;
}

/* ------------------------------------------------------------------ sorting */

/* Selections and edge lists are short (tens): insertion sort, inline, below this. */
#define SHORT_SORT 64

static inline int item_before(const Item *a, const Item *b)
{
    return a->key < b->key || (a->key == b->key && a->rank < b->rank);
}

static int cmp_item(const void *x, const void *y)
{
    return item_before(x, y) ? -1 : item_before(y, x) ? 1 : 0;
}

static void sort_items(Item *v, int n)
{
    if (n > SHORT_SORT) {
        qsort(v, (size_t)n, sizeof(Item), cmp_item);
        return;
    }
    for (int i = 1; i < n; i++) {
        Item x = v[i];
        int j = i;
        for (; j > 0 && item_before(&x, &v[j - 1]); j--) v[j] = v[j - 1];
        v[j] = x;
    }
}

/* The reference's lexsort((ib, ia, d2)): by d2, then a's index, then b's. */
static inline int edge_before(const Edge *a, const Edge *b)
{
    if (a->d2 != b->d2) return a->d2 < b->d2;
    if (a->ra != b->ra) return a->ra < b->ra;
    return a->rb < b->rb;
}

static int cmp_edge(const void *x, const void *y)
{
    return edge_before(x, y) ? -1 : edge_before(y, x) ? 1 : 0;
}

static void sort_edges(Edge *v, int n)
{
    if (n > SHORT_SORT) {
        qsort(v, (size_t)n, sizeof(Edge), cmp_edge);
        return;
    }
    for (int i = 1; i < n; i++) {
        Edge x = v[i];
        int j = i;
        for (; j > 0 && edge_before(&x, &v[j - 1]); j--) v[j] = v[j - 1];
        v[j] = x;
    }
}

/* --------------------------------------------------------------- matching */

/* Greedy one-to-one matches of match_count between the finite points a (fa of them) and
 * b (fb), both sorted along the sweep's axis; na and nb are |A| and |B| (every visible
 * one, finite or not), the ranks index them. */
static int match_sorted(Win *w, const Item *a, int fa, const Item *b, int fb, int na, int nb)
{
    int ne = 0, lo = 0;
    for (int i = 0; i < fa; i++) {
        double ax = a[i].key;
        while (lo < fb && ax - b[lo].key > w->lim) lo++;
        for (int j = lo; j < fb && b[j].key - ax <= w->lim; j++) {
            double d2 = dist2(a[i].p, b[j].p, w->dim);
            if (!(d2 <= w->eps2)) continue;
            if ((size_t)ne == w->cap_edges) {
                size_t cap = 2 * w->cap_edges + 64;
                Edge *grown = PyMem_RawRealloc(w->edges, cap * sizeof(Edge));
                if (!grown) {
                    w->oom = 1;
                    return 0;
                }
                w->edges = grown, w->cap_edges = cap;
            }
            w->edges[ne++] = (Edge){d2, a[i].rank, b[j].rank};
        }
    }
    if (ne == 0) return 0;
    sort_edges(w->edges, ne);
    memset(w->used_a, 0, (size_t)na);
    memset(w->used_b, 0, (size_t)nb);
    int m = 0, most = na < nb ? na : nb;
    for (int e = 0; e < ne && m < most; e++) {
        const Edge *g = &w->edges[e];
        if (w->used_a[g->ra] || w->used_b[g->rb]) continue;
        w->used_a[g->ra] = w->used_b[g->rb] = 1;
        m++;
    }
    return m;
}

/* The finite ones of a selection's k places (xy, (k, dim)) as Items sorted along the
 * sweep's axis, rank = index in the selection, into order; returns their count. */
static int sort_selection(const Win *w, const double *xy, int k, Item *order)
{
    int f = 0;
    for (int t = 0; t < k; t++) {
        const double *p = xy + (Py_ssize_t)t * w->dim;
        if (finite_point(p, w->dim)) order[f++] = (Item){p[w->axis], p, t};
    }
    sort_items(order, f);
    return f;
}

/* window_pairs of the reference: for each pair (i < j) the matches, |A| and |B| into out.
 * sel[v] (k[v] sample indices of view v); sorted[v] their finite places, sorted (f[v]). */
static void window_pairs(Win *w, i64 *const *sel, const int *k, Item *const *sorted, const int *f, double *out)
{
    int P = w->P, q = 0;
    for (int i = 0; i < P; i++) {
        for (int j = i + 1; j < P; j++, q++) {
            i64 n_i = w->off[i + 1] - w->off[i], n_j = w->off[j + 1] - w->off[j];
            const unsigned char *vi = w->vis + P * w->off[i] + j * n_i; /* views[i].visible[j] */
            const unsigned char *vj = w->vis + P * w->off[j] + i * n_j;
            int na = 0, nb = 0, fa = 0, fb = 0;
            /* each feature's index in A (B): among the visible ones, in selection order */
            for (int t = 0; t < k[i]; t++) w->rank_a[t] = vi[sel[i][t]] ? na++ : -1;
            for (int t = 0; t < k[j]; t++) w->rank_b[t] = vj[sel[j][t]] ? nb++ : -1;
            if (na && nb) { /* A and B in sweep order */
                for (int t = 0; t < f[i]; t++) {
                    int r = w->rank_a[sorted[i][t].rank];
                    if (r >= 0) w->a[fa++] = (Item){sorted[i][t].key, sorted[i][t].p, r};
                }
                for (int t = 0; t < f[j]; t++) {
                    int r = w->rank_b[sorted[j][t].rank];
                    if (r >= 0) w->b[fb++] = (Item){sorted[j][t].key, sorted[j][t].p, r};
                }
            }
            out[3 * q] = (na && nb) ? (double)match_sorted(w, w->a, fa, w->b, fb, na, nb) : 0.0;
            out[3 * q + 1] = (double)na;
            out[3 * q + 2] = (double)nb;
        }
    }
}

/* ------------------------------------------------------------------ a cell */

/* View v's selection selp[v] (kk[v] samples) at its samples' points: gathered into the
 * view's scratch and sorted. */
static void place_on_samples(const Win *w, Cell *c, int v)
{
    double *xy = c->xy + (size_t)v * c->K * w->dim;
    for (int t = 0; t < c->kk[v]; t++)
        memcpy(xy + (Py_ssize_t)t * w->dim, w->pts + (w->off[v] + c->selp[v][t]) * w->dim,
               sizeof(double) * (size_t)w->dim);
    c->ff[v] = sort_selection(w, xy, c->kk[v], c->sortp[v]);
}

/* score_cell's pairs: the detector's selection (at its places) into own, then per draw
 * the uniform draw's (already drawn: uniform_rows, uniform_more) into uni and the rotated draw's
 * into rot.  No Python object is touched: runs without the GIL. */
void cell_run(Win *w, Cell *c)
{
    int P = w->P;
    Py_ssize_t stride = (Py_ssize_t)P * (P - 1) / 2 * 3, width = c->sel_off[P];
    for (int v = 0; v < P; v++) {
        c->selp[v] = (i64 *)c->sel + c->sel_off[v];
        c->kk[v] = (int)(c->sel_off[v + 1] - c->sel_off[v]);
        c->sortp[v] = c->sorted + (size_t)v * c->K;
        c->ff[v] = sort_selection(w, c->placed + c->sel_off[v] * w->dim, c->kk[v], c->sortp[v]);
    }
    window_pairs(w, c->selp, c->kk, c->sortp, c->ff, c->own);
    for (Py_ssize_t d = 0; d < c->draws && !w->oom; d++) {
        /* uniform: the draw's features, view by view */
        for (int v = 0; v < P; v++) {
            c->selp[v] = (i64 *)c->uni_sel + d * width + c->sel_off[v];
            c->kk[v] = (int)c->uni_count[d * P + v];
            place_on_samples(w, c, v);
        }
        window_pairs(w, c->selp, c->kk, c->sortp, c->ff, c->uni + d * stride);
        /* rotated: the selection shifted along its scan, the samples on no candidate dropped */
        for (int v = 0; v < P; v++) {
            i64 n = w->off[v + 1] - w->off[v], sh = c->shifts[d * P + v];
            const i64 *own = c->sel + c->sel_off[v];
            int k = (int)(c->sel_off[v + 1] - c->sel_off[v]);
            c->selp[v] = c->sel_r + (size_t)v * c->K;
            c->kk[v] = 0;
            for (int t = 0; t < k; t++) {
                i64 s = sh ? (own[t] + sh) % n : own[t]; /* shift 0: the reference drew none, kept it */
                if (!sh || w->cand[w->off[v] + s]) c->selp[v][c->kk[v]++] = s;
            }
            place_on_samples(w, c, v);
        }
        window_pairs(w, c->selp, c->kk, c->sortp, c->ff, c->rot + d * stride);
    }
}
