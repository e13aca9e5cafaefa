/* The neighbour lists' grid in linear time (see _protocol.h): the reference's cells,
 * found by sorting one integer key per sample and sweeping the sorted cells. */

#include "_protocol.h"

/* MAX_GRID_ROWS is 3^(MAX_GRID_DIM - 1): a C99 compile-time check (an array of size -1 otherwise). */
typedef char grid_rows_check[MAX_GRID_ROWS == (MAX_GRID_DIM == 3 ? 9 : MAX_GRID_DIM == 2 ? 3 : 1) ? 1 : -1];

/* LSD radix sort of v (n) by key, 11 bits a pass over the bits the keys use; stable, so
 * the samples of one cell stay ascending.  tmp: scratch of n. */
static void radix_sort(Keyed *v, Keyed *tmp, Py_ssize_t n, uint64_t max_key)
{
    enum { BITS = 11, BUCKETS = 1 << BITS };
    Py_ssize_t count[BUCKETS];
    for (int shift = 0; shift < 64 && (max_key >> shift) != 0; shift += BITS) {
        memset(count, 0, sizeof count);
        for (Py_ssize_t i = 0; i < n; i++) count[(v[i].key >> shift) & (BUCKETS - 1)]++;
        Py_ssize_t at = 0;
        for (int b = 0; b < BUCKETS; b++) {
            Py_ssize_t c = count[b];
            count[b] = at;
            at += c;
        }
        for (Py_ssize_t i = 0; i < n; i++) tmp[count[(v[i].key >> shift) & (BUCKETS - 1)]++] = v[i];
        memcpy(v, tmp, sizeof(Keyed) * (size_t)n);
    }
}

/* The reference's neighbour lists of the n points (dim 1..3) within eps, in two passes
 * (grid_build, then grid_fill into the caller's buffer: no list is held twice).
 * Each point's cell floor(p / eps) is one key, x fastest, with a margin of one cell on
 * every side so that the cells x - 1 .. x + 1 of a row of the grid are three consecutive
 * keys.  Sorted, the cells are swept once for each of the 3^(dim - 1) rows (y, z offsets)
 * around them: the first cell of a row at or after a cell's key minus one only moves
 * forward as the cells do, so finding every cell's neighbours costs one pass each.
 * grid_build counts each row (g->starts, n + 1); returns 0, 1 when a cell index or the
 * key does not fit 62 bits (the caller takes another path), -1 out of memory.  Both run
 * without the GIL; grid_free releases what grid_build holds (always call it). */
int grid_build(const double *pts, Py_ssize_t n, int dim, double eps, Grid *g)
{
    memset(g, 0, sizeof *g);
    g->pts = pts, g->n = n, g->dim = dim, g->eps2 = eps * eps;
    g->n_rows = 1;
    for (int c = 1; c < dim; c++) g->n_rows *= 3;
    Keyed *tmp = malloc(sizeof(Keyed) * (size_t)(n + 1));
    i64 *cells = malloc(sizeof(i64) * (size_t)(n * dim + 1));
    int status = -1;
    g->kv = malloc(sizeof(Keyed) * (size_t)(n + 1));
    g->cell_of = malloc(sizeof(i64) * (size_t)(n + 1));
    g->starts = calloc((size_t)n + 1, sizeof(i64));
    if (!tmp || !cells || !g->kv || !g->cell_of || !g->starts) goto done;
    i64 lo[MAX_GRID_DIM], hi[MAX_GRID_DIM];
    for (int c = 0; c < dim; c++) lo[c] = INT64_MAX, hi[c] = INT64_MIN;
    Py_ssize_t m = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        g->cell_of[i] = -1;
        if (!finite_point(pts + i * dim, dim)) continue;
        for (int c = 0; c < dim; c++) {
            double q = floor(pts[i * dim + c] / eps); /* np.floor(P / eps).astype(np.int64) */
            if (!(fabs(q) < 1.0e18)) {
                status = 1;
                goto done;
            }
            i64 v = (i64)q;
            cells[i * dim + c] = v;
            if (v < lo[c]) lo[c] = v;
            if (v > hi[c]) hi[c] = v;
        }
        g->kv[m++].idx = i;
    }
    uint64_t mult[MAX_GRID_DIM], total = 1;
    for (int c = 0; c < dim; c++) {
        mult[c] = total;
        uint64_t span = m ? (uint64_t)(hi[c] - lo[c]) + 3u : 1u; /* a free cell on each side */
        if (span > (UINT64_C(1) << 62) / total) {
            status = 1;
            goto done;
        }
        total *= span;
    }
    for (Py_ssize_t t = 0; t < m; t++) {
        uint64_t key = 0;
        for (int c = 0; c < dim; c++) key += (uint64_t)(cells[g->kv[t].idx * dim + c] - lo[c] + 1) * mult[c];
        g->kv[t].key = key;
    }
    radix_sort(g->kv, tmp, m, total - 1);
    g->ufirst = malloc(sizeof(i64) * (size_t)(m + 1));
    if (!g->ufirst) goto done;
    Py_ssize_t n_u = 0;
    for (Py_ssize_t t = 0; t < m; t++) {
        if (t == 0 || g->kv[t].key != g->kv[t - 1].key) g->ufirst[n_u++] = t;
        g->cell_of[g->kv[t].idx] = n_u - 1;
    }
    g->ufirst[n_u] = m;
    /* each cell's grid rows: the samples kv[span[2 (u n_rows + r)] .. span[2 (u n_rows + r) + 1]) */
    g->span = malloc(sizeof(i64) * (size_t)(2 * n_u * g->n_rows + 1));
    if (!g->span) goto done;
    Py_ssize_t cursor[MAX_GRID_ROWS] = {0};
    for (Py_ssize_t u = 0; u < n_u; u++) {
        uint64_t key = g->kv[g->ufirst[u]].key;
        for (int r = 0; r < g->n_rows; r++) {
            int64_t off = 0;
            for (int c = 1, q = r; c < dim; c++, q /= 3) off += (int64_t)((q % 3) - 1) * (int64_t)mult[c];
            uint64_t first = key + (uint64_t)off - 1u, last = first + 2u; /* no wrap: the margin */
            Py_ssize_t a = cursor[r];
            while (a < n_u && g->kv[g->ufirst[a]].key < first) a++;
            cursor[r] = a;
            Py_ssize_t b = a;
            while (b < n_u && g->kv[g->ufirst[b]].key <= last) b++;
            g->span[2 * (u * g->n_rows + r)] = g->ufirst[a];
            g->span[2 * (u * g->n_rows + r) + 1] = g->ufirst[b];
        }
    }
    /* the rows' lengths, then their starts */
    for (Py_ssize_t i = 0; i < n; i++) {
        i64 u = g->cell_of[i], k = 0;
        if (u >= 0) {
            const double *p = pts + i * dim;
            const i64 *sp = g->span + 2 * u * g->n_rows;
            for (int r = 0; r < g->n_rows; r++)
                for (i64 s = sp[2 * r]; s < sp[2 * r + 1]; s++)
                    k += dist2(p, pts + g->kv[s].idx * dim, dim) <= g->eps2;
        }
        g->starts[i + 1] = g->starts[i] + k;
    }
    status = 0;
done:
    free(tmp);
    free(cells);
    return status;
}

/* The members of grid_build's rows into members (g->starts[n] of them), each row
 * ascending without sorting: being within eps is symmetric ((a - b)^2 and (b - a)^2 are
 * the same double, and so are the cells' offsets), so row i holds j exactly when row j
 * holds i; writing j into the rows of all its neighbours, for j ascending, fills every
 * row in ascending order.  Returns 0, -1 out of memory. */
int grid_fill(const Grid *g, i64 *members)
{
    i64 *fill = malloc(sizeof(i64) * (size_t)(g->n + 1));
    if (!fill) return -1;
    memcpy(fill, g->starts, sizeof(i64) * (size_t)(g->n + 1));
    const int dim = g->dim;
    for (Py_ssize_t j = 0; j < g->n; j++) {
        i64 u = g->cell_of[j];
        if (u < 0) continue;
        const double *p = g->pts + j * dim;
        const i64 *sp = g->span + 2 * u * g->n_rows;
        for (int r = 0; r < g->n_rows; r++)
            for (i64 s = sp[2 * r]; s < sp[2 * r + 1]; s++) {
                i64 i = g->kv[s].idx;
                if (dist2(p, g->pts + i * dim, dim) <= g->eps2) members[fill[i]++] = j;
            }
    }
    free(fill);
    return 0;
}

void grid_free(Grid *g)
{
    free(g->kv);
    free(g->cell_of);
    free(g->starts);
    free(g->ufirst);
    free(g->span);
    memset(g, 0, sizeof *g);
}
