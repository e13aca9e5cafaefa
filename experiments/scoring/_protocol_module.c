/* The module: buffers, the entry points' checks and results, the method table (see _protocol.h). */

#include "_protocol.h"

/* ---------------------------------------------------------------- buffers */

/* A C-contiguous buffer of float64 ('d'), int64 ('q') or bytes ('B': uint8 or bool). */
static int get_buf(PyObject *o, Py_buffer *b, char kind, int writable, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, b, flags) < 0) {
        b->obj = NULL;
        return -1;
    }
    const char *f = b->format ? b->format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    int ok;
    if (kind == 'd') ok = b->itemsize == 8 && f[0] == 'd' && f[1] == '\0';
    else if (kind == 'q') ok = b->itemsize == 8 && (f[0] == 'q' || f[0] == 'l') && f[1] == '\0';
    else ok = b->itemsize == 1 && (f[0] == 'B' || f[0] == '?') && f[1] == '\0';
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s must be a contiguous %s buffer", name,
                     kind == 'd' ? "float64" : kind == 'q' ? "int64" : "uint8");
        PyBuffer_Release(b);
        b->obj = NULL;
        return -1;
    }
    return 0;
}

static void release(Py_buffer *bufs, int n)
{
    for (int i = 0; i < n; i++)
        if (bufs[i].obj) PyBuffer_Release(&bufs[i]);
}

static Py_ssize_t n_items(const Py_buffer *b) { return b->len / b->itemsize; }

static int cmp_i64(const void *x, const void *y)
{
    i64 a = *(const i64 *)x, b = *(const i64 *)y;
    return (a > b) - (a < b);
}


/* ------------------------------------------------------- neighbour lists */

typedef struct {
    const i64 *cells; /* n * dim */
    int dim;
} CellOrder;

static CellOrder g_order; /* qsort has no context argument: set under the GIL, sorted under it */

static int cmp_cells(const i64 *a, const i64 *b, int dim)
{
    for (int c = 0; c < dim; c++)
        if (a[c] != b[c]) return a[c] < b[c] ? -1 : 1;
    return 0;
}

static int cmp_by_cell(const void *x, const void *y)
{
    i64 i = *(const i64 *)x, j = *(const i64 *)y;
    int c = cmp_cells(g_order.cells + i * g_order.dim, g_order.cells + j * g_order.dim, g_order.dim);
    return c ? c : (i > j) - (i < j);
}

/* neighbours(points, dim, eps) -> (starts bytes, members bytes), int64; or None where the
 * grid's cells would not fit an int64 (the Python path then runs). */
static PyObject *py_neighbours(PyObject *self, PyObject *args)
{
    PyObject *po, *result = NULL;
    int dim;
    double eps;
    if (!PyArg_ParseTuple(args, "Oid:neighbours", &po, &dim, &eps)) return NULL;
    if (dim < 1 || dim > MAX_GRID_DIM || !(eps > 0.0) || !isfinite(eps)) {
        PyErr_SetString(PyExc_ValueError, "dim must be 1..3 and eps finite and > 0");
        return NULL;
    }
    Py_buffer pb;
    if (get_buf(po, &pb, 'd', 0, "points") < 0) return NULL;
    const double *pts = pb.buf;
    Py_ssize_t n = n_items(&pb) / dim;
    i64 *cells = NULL, *ord = NULL, *starts = NULL, *row = NULL; /* the other path's, below */
    i64 *members = NULL;
    Py_ssize_t n_mem = 0, cap = 0, n_fin = 0;
    if (n_items(&pb) != n * dim) {
        PyErr_SetString(PyExc_ValueError, "points must hold a whole number of points");
        goto done;
    }
    {
        Grid g;
        int status;
        Py_BEGIN_ALLOW_THREADS
        status = grid_build(pts, n, dim, eps, &g);
        Py_END_ALLOW_THREADS
        if (status == 0) {
            /* the lists straight into the bytes returned: no copy of millions of members */
            PyObject *sb = PyBytes_FromStringAndSize((const char *)g.starts, (Py_ssize_t)(sizeof(i64) * (size_t)(n + 1)));
            PyObject *mb = sb ? PyBytes_FromStringAndSize(NULL, (Py_ssize_t)(sizeof(i64) * (size_t)g.starts[n])) : NULL;
            if (mb) {
                i64 *members = (i64 *)PyBytes_AS_STRING(mb);
                Py_BEGIN_ALLOW_THREADS
                status = grid_fill(&g, members);
                Py_END_ALLOW_THREADS
            }
            grid_free(&g);
            if (mb && status == 0) result = PyTuple_Pack(2, sb, mb);
            else if (mb) PyErr_NoMemory();
            Py_XDECREF(sb);
            Py_XDECREF(mb);
            goto done;
        }
        grid_free(&g);
        if (status < 0) {
            PyErr_NoMemory();
            goto done;
        }
        /* status 1: a grid whose key does not fit 62 bits; the cells compared one by one */
    }
    cells = PyMem_Malloc(sizeof(i64) * (size_t)(n * dim + 1));
    ord = PyMem_Malloc(sizeof(i64) * (size_t)(n + 1));
    starts = PyMem_Calloc((size_t)n + 1, sizeof(i64));
    row = PyMem_Malloc(sizeof(i64) * (size_t)(n + 1));
    if (!cells || !ord || !starts || !row) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!finite_point(pts + i * dim, dim)) continue;
        for (int c = 0; c < dim; c++) {
            double q = floor(pts[i * dim + c] / eps); /* np.floor(P / eps).astype(np.int64) */
            if (!(fabs(q) < 4.0e18)) {
                result = Py_NewRef(Py_None);
                goto done;
            }
            cells[i * dim + c] = (i64)q;
        }
        ord[n_fin++] = i;
    }
    g_order.cells = cells;
    g_order.dim = dim;
    qsort(ord, (size_t)n_fin, sizeof(i64), cmp_by_cell);
    double eps2 = eps * eps;
    int n_off = 1;
    for (int c = 0; c < dim; c++) n_off *= 3;
    for (Py_ssize_t i = 0; i < n; i++) {
        Py_ssize_t k = 0;
        if (finite_point(pts + i * dim, dim)) {
            for (int o = 0; o < n_off; o++) {
                i64 target[MAX_GRID_DIM];
                for (int c = 0, r = o; c < dim; c++, r /= 3) target[c] = cells[i * dim + c] + (r % 3) - 1;
                Py_ssize_t lo = 0, hi = n_fin; /* the first point of a cell >= target */
                while (lo < hi) {
                    Py_ssize_t mid = lo + (hi - lo) / 2;
                    if (cmp_cells(cells + ord[mid] * dim, target, dim) < 0) lo = mid + 1;
                    else hi = mid;
                }
                for (; lo < n_fin && cmp_cells(cells + ord[lo] * dim, target, dim) == 0; lo++) {
                    i64 j = ord[lo];
                    if (dist2(pts + i * dim, pts + j * dim, dim) <= eps2) row[k++] = j;
                }
            }
            qsort(row, (size_t)k, sizeof(i64), cmp_i64);
        }
        if (n_mem + k > cap) {
            Py_ssize_t want = 2 * (n_mem + k) + 16;
            i64 *grown = PyMem_Realloc(members, sizeof(i64) * (size_t)want);
            if (!grown) {
                PyErr_NoMemory();
                goto done;
            }
            members = grown;
            cap = want;
        }
        memcpy(members + n_mem, row, sizeof(i64) * (size_t)k);
        n_mem += k;
        starts[i + 1] = n_mem;
    }
    result = Py_BuildValue("(y#y#)", (const char *)starts, (Py_ssize_t)(sizeof(i64) * (size_t)(n + 1)),
                           (const char *)(members ? members : row), (Py_ssize_t)(sizeof(i64) * (size_t)n_mem));
done:
    PyMem_Free(cells);
    PyMem_Free(ord);
    PyMem_Free(starts);
    PyMem_Free(row);
    PyMem_Free(members);
    PyBuffer_Release(&pb);
    return result;
}

/* suppress(order, starts, members, n, limit, out) -> the number kept, written to out. */
static PyObject *py_suppress(PyObject *self, PyObject *args)
{
    PyObject *oo, *so, *mo, *outo;
    Py_ssize_t n, limit;
    if (!PyArg_ParseTuple(args, "OOOnnO:suppress", &oo, &so, &mo, &n, &limit, &outo)) return NULL;
    Py_buffer b[4] = {{0}};
    PyObject *result = NULL;
    unsigned char *blocked = NULL;
    if (get_buf(oo, &b[0], 'q', 0, "order") < 0 || get_buf(so, &b[1], 'q', 0, "starts") < 0 ||
        get_buf(mo, &b[2], 'q', 0, "members") < 0 || get_buf(outo, &b[3], 'q', 1, "out") < 0)
        goto done;
    const i64 *order = b[0].buf;
    Py_ssize_t m = n_items(&b[0]);
    if (n < 0 || n_items(&b[1]) != n + 1 || n_items(&b[3]) < m ||
        !csr_ok(b[1].buf, n, b[2].buf, n_items(&b[2]))) {
        PyErr_SetString(PyExc_ValueError, "starts, members and out do not describe n samples");
        goto done;
    }
    for (Py_ssize_t t = 0; t < m; t++)
        if (order[t] < 0 || order[t] >= n) {
            PyErr_SetString(PyExc_ValueError, "order must hold sample indices in [0, n)");
            goto done;
        }
    blocked = PyMem_Calloc((size_t)n + 1, 1);
    if (!blocked) {
        PyErr_NoMemory();
        goto done;
    }
    result = PyLong_FromSsize_t(suppress_core(order, m, b[1].buf, b[2].buf, blocked, limit, b[3].buf));
done:
    PyMem_Free(blocked);
    release(b, 4);
    return result;
}

/* The buffers of uniform and uniform_more: cand, batch, starts, members, kept, count,
 * opened, and (uniform_more) picks; checked, and the Rows over them with its scratch. */
enum { U_CAND, U_BATCH, U_STARTS, U_MEMBERS, U_KEPT, U_COUNT, U_OPENED, U_PICKS, N_UBUFS };

static int rows_from(PyObject **o, int nb, Py_buffer *b, Py_ssize_t n, Py_ssize_t k, Rows *r, void **mem)
{
    static const char *names[N_UBUFS] = {"cand", "batch", "starts", "members", "kept", "count", "opened", "picks"};
    for (int i = 0; i < nb; i++) /* uniform writes kept, count and opened; uniform_more kept and count */
        if (get_buf(o[i], &b[i], 'q', i == U_KEPT || i == U_COUNT || (i == U_OPENED && nb == U_PICKS), names[i]) < 0)
            return -1;
    const i64 *cand = b[U_CAND].buf, *batch = b[U_BATCH].buf;
    Py_ssize_t n_cand = n_items(&b[U_CAND]), draws = n_items(&b[U_COUNT]), m = draws ? n_items(&b[U_BATCH]) / draws : 0;
    if (n < 0 || k < 1 || n_cand < 1 || n_items(&b[U_STARTS]) != n + 1 || m * draws != n_items(&b[U_BATCH]) ||
        n_items(&b[U_KEPT]) != draws * k || n_items(&b[U_OPENED]) != draws ||
        !csr_ok(b[U_STARTS].buf, n, b[U_MEMBERS].buf, n_items(&b[U_MEMBERS]))) {
        PyErr_SetString(PyExc_ValueError, "uniform: the buffers do not describe one view's draws");
        return -1;
    }
    for (Py_ssize_t t = 0; t < n_cand; t++)
        if (cand[t] < 0 || cand[t] >= n || (t && cand[t] <= cand[t - 1])) {
            PyErr_SetString(PyExc_ValueError, "uniform: cand must hold sample indices in [0, n), ascending");
            return -1;
        }
    for (Py_ssize_t t = 0; t < m * draws; t++)
        if (batch[t] < 0 || batch[t] >= n_cand) {
            PyErr_SetString(PyExc_ValueError, "uniform: batch must hold positions in [0, len(cand))");
            return -1;
        }
    if (draws >= (Py_ssize_t)UINT32_MAX) { /* a row's mark, d + 1, must fit */
        PyErr_SetString(PyExc_ValueError, "uniform: too many draws");
        return -1;
    }
    /* scratch: the open candidates (n_cand), seen (n_cand), blocked (n) */
    char *cur = *mem = PyMem_Calloc((size_t)n_cand * (sizeof(i64) + sizeof(uint32_t)) + ((size_t)n + 1) *
                                    sizeof(uint32_t), 1);
    if (!cur) {
        PyErr_NoMemory();
        return -1;
    }
    uint32_t *seen = (uint32_t *)(void *)(cur + n_cand * sizeof(i64));
    *r = (Rows){.cand = cand, .n_cand = n_cand, .k = k, .batch = batch, .draws = draws, .m = m,
                .starts = b[U_STARTS].buf, .members = b[U_MEMBERS].buf, .seen = seen, .blocked = seen + n_cand,
                .kept = b[U_KEPT].buf, .count = b[U_COUNT].buf};
    return 0;
}

/* uniform(cand, batch, starts, members, n, k, kept, count, opened) -> None: uniform_rows of
 * one view; draws = len(count), the batch's rows len(batch) / draws long. */
static PyObject *py_uniform(PyObject *self, PyObject *args)
{
    PyObject *o[N_UBUFS];
    Py_ssize_t n, k;
    if (!PyArg_ParseTuple(args, "OOOOnnOOO:uniform", &o[U_CAND], &o[U_BATCH], &o[U_STARTS], &o[U_MEMBERS], &n, &k,
                          &o[U_KEPT], &o[U_COUNT], &o[U_OPENED]))
        return NULL;
    Py_buffer b[N_UBUFS];
    memset(b, 0, sizeof b);
    void *mem = NULL;
    Rows r;
    PyObject *result = NULL;
    if (rows_from(o, U_PICKS, b, n, k, &r, &mem) == 0) {
        uniform_rows(&r, b[U_OPENED].buf, mem);
        result = Py_NewRef(Py_None);
    }
    PyMem_Free(mem);
    release(b, N_UBUFS);
    return result;
}

/* uniform_more(cand, batch, starts, members, n, k, kept, count, opened, picks) -> None:
 * uniform_more of one view, after uniform (its kept, count and opened). */
static PyObject *py_uniform_more(PyObject *self, PyObject *args)
{
    PyObject *o[N_UBUFS];
    Py_ssize_t n, k;
    if (!PyArg_ParseTuple(args, "OOOOnnOOOO:uniform_more", &o[U_CAND], &o[U_BATCH], &o[U_STARTS], &o[U_MEMBERS],
                          &n, &k, &o[U_KEPT], &o[U_COUNT], &o[U_OPENED], &o[U_PICKS]))
        return NULL;
    Py_buffer b[N_UBUFS];
    memset(b, 0, sizeof b);
    void *mem = NULL;
    Rows r;
    PyObject *result = NULL;
    if (rows_from(o, N_UBUFS, b, n, k, &r, &mem) == 0) {
        if (uniform_more(&r, b[U_OPENED].buf, b[U_PICKS].buf, n_items(&b[U_PICKS]), mem) == 0)
            result = Py_NewRef(Py_None);
        else
            PyErr_SetString(PyExc_ValueError, "uniform_more: opened and picks do not fit the rows");
    }
    PyMem_Free(mem);
    release(b, N_UBUFS);
    return result;
}

enum { B_PTS, B_OFF, B_VIS, B_CAND, B_SEL, B_SELOFF, B_PLACED, B_UNISEL, B_UNICOUNT, B_SHIFTS, B_OWN, B_UNI, B_ROT,
       N_BUFS };

/* Whether the buffers describe one window of P views (module docstring of protocol_fast). */
static int cell_ok(Py_buffer *b, int P, int dim, Py_ssize_t draws, int *kmax)
{
    const i64 *off = b[B_OFF].buf, *sel_off = b[B_SELOFF].buf, *sel = b[B_SEL].buf;
    Py_ssize_t npairs = (Py_ssize_t)P * (P - 1) / 2;
    if (off[0] != 0 || sel_off[0] != 0) return 0;
    for (int v = 0; v < P; v++)
        if (off[v + 1] < off[v] || sel_off[v + 1] < sel_off[v] || sel_off[v + 1] - sel_off[v] > INT32_MAX / 2)
            return 0;
    i64 N = off[P];
    if (n_items(&b[B_PTS]) != N * dim || n_items(&b[B_CAND]) != N || n_items(&b[B_VIS]) != P * N ||
        n_items(&b[B_SEL]) != sel_off[P] || n_items(&b[B_PLACED]) != sel_off[P] * dim ||
        n_items(&b[B_UNISEL]) != draws * sel_off[P] || n_items(&b[B_UNICOUNT]) != draws * P ||
        n_items(&b[B_SHIFTS]) != draws * P || n_items(&b[B_OWN]) != npairs * 3 ||
        n_items(&b[B_UNI]) != draws * npairs * 3 || n_items(&b[B_ROT]) != draws * npairs * 3)
        return 0;
    *kmax = 0;
    for (int v = 0; v < P; v++) {
        i64 n = off[v + 1] - off[v], k = sel_off[v + 1] - sel_off[v];
        for (i64 t = sel_off[v]; t < sel_off[v + 1]; t++)
            if (sel[t] < 0 || sel[t] >= n) return 0;
        if (k > *kmax) *kmax = (int)k;
    }
    return 1;
}

/* Whether every draw's shifts and uniform features name samples of their views, at most a
 * selection's count of them (read without the GIL). */
static int draws_ok(const Win *w, const Cell *c)
{
    Py_ssize_t width = c->sel_off[w->P];
    for (Py_ssize_t d = 0; d < c->draws; d++) {
        for (int v = 0; v < w->P; v++) {
            i64 n = w->off[v + 1] - w->off[v], sh = c->shifts[d * w->P + v], u = c->uni_count[d * w->P + v];
            const i64 *us = c->uni_sel + d * width + c->sel_off[v];
            if (sh < 0 || (sh > 0 && sh >= n)) return 0;
            if (u < 0 || u > c->sel_off[v + 1] - c->sel_off[v]) return 0;
            for (i64 t = 0; t < u; t++)
                if (us[t] < 0 || us[t] >= n) return 0;
        }
    }
    return 1;
}

/* cell(dim, eps, pts, off, vis, cand, sel, sel_off, placed, draws, uni_sel, uni_count, shifts,
 *      own, uni, rot) -> None; the pairs written to own, uni and rot. */
static PyObject *py_cell(PyObject *self, PyObject *args)
{
    PyObject *o[N_BUFS];
    int dim;
    double eps;
    Py_ssize_t draws;
    if (!PyArg_ParseTuple(args, "idOOOOOOOnOOOOOO:cell", &dim, &eps, &o[B_PTS], &o[B_OFF], &o[B_VIS], &o[B_CAND],
                          &o[B_SEL], &o[B_SELOFF], &o[B_PLACED], &draws, &o[B_UNISEL], &o[B_UNICOUNT], &o[B_SHIFTS],
                          &o[B_OWN], &o[B_UNI], &o[B_ROT]))
        return NULL;
    static const char kinds[N_BUFS] = {'d', 'q', 'B', 'B', 'q', 'q', 'd', 'q', 'q', 'q', 'd', 'd', 'd'};
    static const char *names[N_BUFS] = {"pts", "off", "vis", "cand", "sel", "sel_off", "placed", "uni_sel",
                                        "uni_count", "shifts", "own", "uni", "rot"};
    Py_buffer b[N_BUFS];
    memset(b, 0, sizeof b);
    PyObject *result = NULL;
    void *mem = NULL;
    Win w = {0};
    for (int i = 0; i < N_BUFS; i++)
        if (get_buf(o[i], &b[i], kinds[i], i >= B_OWN, names[i]) < 0) goto done;
    int P = (int)n_items(&b[B_OFF]) - 1;
    int kmax;
    if (dim < 1 || dim > MAX_DIM || !(eps > 0.0) || !isfinite(eps) || draws < 0 || P < 0 ||
        n_items(&b[B_SELOFF]) != P + 1 || !cell_ok(b, P, dim, draws, &kmax)) {
        PyErr_SetString(PyExc_ValueError, "cell: the buffers do not describe one window (protocol_fast.cell_pairs)");
        goto done;
    }
    /* scratch, one block: per view a rotated selection, the points and sorted items; the matching's */
    size_t K = (size_t)kmax + 1, nv = (size_t)P + 1;
    size_t sz_sel = nv * K * sizeof(i64), sz_xy = nv * K * (size_t)dim * sizeof(double),
           sz_sorted = nv * K * sizeof(Item), sz_ab = K * sizeof(Item), sz_rank = K * sizeof(int);
    size_t total = sz_sel + sz_xy + sz_sorted + 2 * sz_ab + 2 * sz_rank + 2 * K +
                   nv * (sizeof(i64 *) + sizeof(Item *) + 2 * sizeof(int)) + 128;
    mem = PyMem_RawCalloc(1, total);
    if (!mem) {
        PyErr_NoMemory();
        goto done;
    }
    char *cur = mem;
#define TAKE(ptr, type, size) (ptr = (type)(void *)cur, cur += ((size) + 7) / 8 * 8)
    Cell c = {.sel = b[B_SEL].buf, .sel_off = b[B_SELOFF].buf, .placed = b[B_PLACED].buf, .uni_sel = b[B_UNISEL].buf,
              .uni_count = b[B_UNICOUNT].buf, .shifts = b[B_SHIFTS].buf, .draws = draws, .own = b[B_OWN].buf,
              .uni = b[B_UNI].buf, .rot = b[B_ROT].buf, .K = (int)K};
    TAKE(c.sel_r, i64 *, sz_sel);
    TAKE(c.xy, double *, sz_xy);
    TAKE(c.sorted, Item *, sz_sorted);
    TAKE(w.a, Item *, sz_ab);
    TAKE(w.b, Item *, sz_ab);
    TAKE(w.rank_a, int *, sz_rank);
    TAKE(w.rank_b, int *, sz_rank);
    TAKE(w.used_a, unsigned char *, K);
    TAKE(w.used_b, unsigned char *, K);
    TAKE(c.selp, i64 **, nv * sizeof(i64 *));
    TAKE(c.sortp, Item **, nv * sizeof(Item *));
    TAKE(c.kk, int *, nv * sizeof(int));
    TAKE(c.ff, int *, nv * sizeof(int));
#undef TAKE
    w.P = P, w.dim = dim, w.eps2 = eps * eps, w.lim = eps * (1.0 + 1e-9);
    w.pts = b[B_PTS].buf, w.off = b[B_OFF].buf, w.vis = b[B_VIS].buf, w.cand = b[B_CAND].buf;
    /* the sweep along the axis the points spread widest over: any axis is exact, this one skips most */
    double lo[MAX_DIM], hi[MAX_DIM], widest = -1.0;
    for (int a = 0; a < dim; a++) lo[a] = INFINITY, hi[a] = -INFINITY;
    for (i64 s = 0; s < w.off[P]; s++)
        if (finite_point(w.pts + s * dim, dim))
            for (int a = 0; a < dim; a++) {
                double x = w.pts[s * dim + a];
                lo[a] = x < lo[a] ? x : lo[a], hi[a] = x > hi[a] ? x : hi[a];
            }
    for (int a = 0; a < dim; a++)
        if (hi[a] - lo[a] > widest) widest = hi[a] - lo[a], w.axis = a;
    int ok;
    Py_BEGIN_ALLOW_THREADS
    ok = draws_ok(&w, &c);
    if (ok) cell_run(&w, &c);
    Py_END_ALLOW_THREADS
    if (!ok) PyErr_SetString(PyExc_ValueError, "cell: a draw's features or shift name no sample of its view");
    else result = w.oom ? PyErr_NoMemory() : Py_NewRef(Py_None);
done:
    PyMem_RawFree(w.edges);
    PyMem_RawFree(mem);
    release(b, N_BUFS);
    return result;
}

static PyMethodDef protocol_methods[] = {
    {"neighbours", py_neighbours, METH_VARARGS,
     "neighbours(points, dim, eps) -> (starts, members) as bytes of int64, or None (cells past int64).\n\n"
     "points: contiguous float64 buffer of (n, dim) points, dim 1..3; the samples within eps of each "
     "(itself included, finite points only), members ascending: protocol._neighbour_lists."},
    {"suppress", py_suppress, METH_VARARGS,
     "suppress(order, starts, members, n, limit, out) -> the number kept, written to out (int64, len(order)).\n\n"
     "protocol.suppress of order (int64 sample indices) with the neighbour lists (starts, members) of n "
     "samples; limit < 0: no limit."},
    {"uniform", py_uniform, METH_VARARGS,
     "uniform(cand, batch, starts, members, n, k, kept, count, opened) -> None.\n\n"
     "One view's uniform draws of protocol_draws.uniform_draws: each row of batch (positions into cand, the "
     "candidates' sample indices, ascending) read with repeats skipped and suppressed with the neighbour "
     "lists (starts, members) of n samples until k are kept, into kept (draws, k) and count (draws,); "
     "opened (draws,) the candidates a row that ran out leaves open (0: none, or it did not run out)."},
    {"uniform_more", py_uniform_more, METH_VARARGS,
     "uniform_more(cand, batch, starts, members, n, k, kept, count, opened, picks) -> None.\n\n"
     "After uniform: each row with opened[d] > 0 goes on through its open candidates shuffled by "
     "Fisher-Yates with the next opened[d] - 1 of picks: see protocol_fast.uniform_draws."},
    {"cell", py_cell, METH_VARARGS,
     "cell(dim, eps, pts, off, vis, cand, sel, sel_off, placed, draws, uni_sel, uni_count, shifts, "
     "own, uni, rot) -> None.\n\nThe pairs of protocol.score_cell: see protocol_fast.cell_pairs."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef protocol_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "gradedge.experiments.scoring._protocol",
    .m_doc = "Compiled inner loops of gradedge.experiments.scoring.protocol (exact port): neighbour lists, "
             "suppression, the uniform draws' rows, the pairs of a cell's selection and chance draws.",
    .m_size = -1,
    .m_methods = protocol_methods,
};

PyMODINIT_FUNC PyInit__protocol(void) { return PyModule_Create(&protocol_module); }
