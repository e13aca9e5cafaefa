/* The neighbour lists' grid in linear time (see _protocol.h): the reference's cells,
 * found by sorting one integer key per sample and sweeping the sorted cells. */

#include "_protocol.h"

/* (key, sample) of one finite sample, sorted by key then sample. */
typedef struct {
    uint64_t key;
    i64 idx;
} Keyed;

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

/* The reference's neighbour lists of the n points (dim 1..3) within eps, as CSR:
 * *starts_out (n + 1) and *members_out (*n_mem_out), malloc'ed, each row ascending.
 * Each point's cell floor(p / eps) is one key, x fastest, with a margin of one cell on
 * every side so that the cells x - 1 .. x + 1 of a row of the grid are three consecutive
 * keys.  Sorted, the cells are swept once for each of the 3^(dim - 1) rows (y, z offsets)
 * around them: the first cell of a row at or after a cell's key minus one only moves
 * forward as the cells do, so finding every cell's neighbours costs one pass each.
 * Returns 0; 1 when a cell index or the key does not fit 62 bits (the caller takes
 * another path); -1 out of memory.  Runs without the GIL. */
int grid_neighbours(const double *pts, Py_ssize_t n, int dim, double eps, i64 **starts_out, i64 **members_out,
                    Py_ssize_t *n_mem_out)
{
    int status = -1;
    Keyed *kv = malloc(sizeof(Keyed) * (size_t)(n + 1)), *tmp = malloc(sizeof(Keyed) * (size_t)(n + 1));
    i64 *cells = malloc(sizeof(i64) * (size_t)(n * dim + 1));
    i64 *starts = calloc((size_t)n + 1, sizeof(i64)), *row_at = malloc(sizeof(i64) * (size_t)(n + 1));
    i64 *ufirst = NULL, *members = NULL, *found = NULL;
    Py_ssize_t m = 0, n_u = 0, cap = 0, n_found = 0;
    if (!kv || !tmp || !cells || !starts || !row_at) goto done;
    i64 lo[MAX_GRID_DIM], hi[MAX_GRID_DIM];
    for (int c = 0; c < dim; c++) lo[c] = INT64_MAX, hi[c] = INT64_MIN;
    for (Py_ssize_t i = 0; i < n; i++) {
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
        kv[m++].idx = i;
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
        for (int c = 0; c < dim; c++) key += (uint64_t)(cells[kv[t].idx * dim + c] - lo[c] + 1) * mult[c];
        kv[t].key = key;
    }
    radix_sort(kv, tmp, m, total - 1);
    ufirst = malloc(sizeof(i64) * (size_t)(m + 1));
    if (!ufirst) goto done;
    for (Py_ssize_t t = 0; t < m; t++)
        if (t == 0 || kv[t].key != kv[t - 1].key) ufirst[n_u++] = t;
    ufirst[n_u] = m;
    int n_rows = 1;
    for (int c = 1; c < dim; c++) n_rows *= 3;
    Py_ssize_t cursor[9] = {0};
    double eps2 = eps * eps;
    /* rows in cell order into found, each sample's at row_at[i], its length in starts[i + 1] */
    for (Py_ssize_t u = 0; u < n_u; u++) {
        uint64_t key = kv[ufirst[u]].key;
        Py_ssize_t from[9], to[9]; /* each grid row's samples: kv[from .. to) */
        for (int r = 0; r < n_rows; r++) {
            int64_t off = 0;
            for (int c = 1, q = r; c < dim; c++, q /= 3) off += (int64_t)((q % 3) - 1) * (int64_t)mult[c];
            uint64_t first = key + (uint64_t)off - 1u, last = first + 2u; /* no wrap: the margin */
            Py_ssize_t a = cursor[r];
            while (a < n_u && kv[ufirst[a]].key < first) a++;
            cursor[r] = a;
            Py_ssize_t b = a;
            while (b < n_u && kv[ufirst[b]].key <= last) b++;
            from[r] = ufirst[a], to[r] = ufirst[b];
        }
        for (Py_ssize_t t = ufirst[u]; t < ufirst[u + 1]; t++) {
            i64 i = kv[t].idx;
            const double *p = pts + i * dim;
            Py_ssize_t need = 0;
            for (int r = 0; r < n_rows; r++) need += to[r] - from[r];
            if (n_found + need > cap) {
                Py_ssize_t want = 2 * (n_found + need) + 1024;
                i64 *grown = realloc(found, sizeof(i64) * (size_t)want);
                if (!grown) goto done;
                found = grown, cap = want;
            }
            row_at[i] = n_found;
            for (int r = 0; r < n_rows; r++)
                for (Py_ssize_t s = from[r]; s < to[r]; s++) {
                    i64 j = kv[s].idx;
                    if (dist2(p, pts + j * dim, dim) <= eps2) found[n_found++] = j;
                }
            starts[i + 1] = n_found - row_at[i];
        }
    }
    /* Each row ascending without sorting: being within eps is symmetric ((a - b)^2 and
     * (b - a)^2 are the same double, and so are the cells' offsets), so row i holds j
     * exactly when row j holds i; writing j into the rows of all its neighbours, for j
     * ascending, fills every row in ascending order. */
    members = malloc(sizeof(i64) * (size_t)(n_found + 1));
    if (!members) goto done;
    for (Py_ssize_t i = 0; i < n; i++) starts[i + 1] += starts[i];
    i64 *fill = (i64 *)tmp; /* scratch of n: tmp (Keyed, 16 bytes each) is free again */
    memcpy(fill, starts, sizeof(i64) * (size_t)n);
    for (Py_ssize_t j = 0; j < n; j++) {
        i64 k = starts[j + 1] - starts[j];
        const i64 *row = found + (k ? row_at[j] : 0);
        for (i64 q = 0; q < k; q++) members[fill[row[q]]++] = j;
    }
    *starts_out = starts, *members_out = members, *n_mem_out = n_found;
    starts = NULL, members = NULL;
    status = 0;
done:
    free(kv);
    free(tmp);
    free(cells);
    free(starts);
    free(row_at);
    free(ufirst);
    free(members);
    free(found);
    return status;
}
