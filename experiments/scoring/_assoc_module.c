/* The module: arguments, results, the batch over threads, and the method table (see _assoc.h). */

#include "_assoc.h"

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
    .m_doc = "Compiled search of gradedge.experiments.scoring.association (exact port): group counts and groups.",
    .m_size = -1,
    .m_methods = assoc_methods,
};

PyMODINIT_FUNC PyInit__assoc(void)
{
#if defined(__POPCNT__) && (defined(__GNUC__) || defined(__clang__))
    /* Built with -mpopcnt (setup.py): refuse a CPU without the instruction rather
     * than die of an illegal instruction; association then runs the Python path. */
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
