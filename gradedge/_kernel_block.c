/* gradedge._kernel: feed_block, the streams of a multi-beam block in one call.
 *
 * gradedge.multiring.RingStreams keeps one detector per ring and feeds them a block of
 * columns at a time.  Fed ring by ring, each ring is a Python call (a few µs: as much as
 * a hundred samples' work), and the kernel holds the GIL throughout, so threads over the
 * rings share one core.  feed_block(kernels, ranges, variances) takes the whole block:
 * row k of the (rings, n) float64 ranges and variances goes to kernels[k], and the samples
 * run with the GIL released (the stream, _kernel.c's step, calls no Python), their events
 * kept as plain numbers (Ev) and made Event objects once the GIL is back.  Each row's
 * events are the ones kernels[k].feed(row) returns, in order, from the same states:
 * rings are independent streams, so running them one after another is running them as
 * they arrive.
 *
 * While a call runs without the GIL its kernels are marked busy: another thread's
 * update, feed, run, reset, __init__ or feed_block on one of them raises RuntimeError
 * instead of racing it.  The kernels are held (a reference each) and the blocks' buffers
 * exported for the call, so neither can go away under it.
 */
#include "_kernel.h"

/* A 2-D float64 buffer of shape (rings, n), any strides (a column slice of a sweep is not
 * contiguous and needs no copy). */
static int get_block(PyObject *o, Py_buffer *view, Py_ssize_t rings, const char *name)
{
    if (PyObject_GetBuffer(o, view, PyBUF_RECORDS_RO) < 0)
        return -1;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    if (view->ndim != 2 || view->itemsize != 8 || f[0] != 'd' || f[1] != '\0' || view->shape[0] != rings) {
        PyErr_Format(PyExc_ValueError, "%s must be a 2-D array of format 'd' with %zd rows (one per kernel)",
                     name, rings);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* The events of the rows as a list of lists; NULL with an exception set. */
static PyObject *block_events(Kernel **ks, Py_ssize_t rings, const Ev *evs, Py_ssize_t n, const Py_ssize_t *counts)
{
    PyObject *out = PyList_New(rings);
    if (out == NULL)
        return NULL;
    for (Py_ssize_t k = 0; k < rings; k++) {
        PyObject *row = PyList_New(counts[k]);
        if (row == NULL)
            goto fail;
        PyList_SET_ITEM(out, k, row);
        for (Py_ssize_t j = 0; j < counts[k]; j++) {
            PyObject *e = kernel_event(ks[k], &evs[k * n + j]);
            if (e == NULL)
                goto fail;
            PyList_SET_ITEM(row, j, e);
        }
    }
    return out;
fail:
    Py_DECREF(out);
    return NULL;
}

PyObject *kernel_feed_block(PyObject *self, PyObject *args)
{
    PyObject *seq, *ro, *vo, *out = NULL;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOO:feed_block", &seq, &ro, &vo))
        return NULL;
    PyObject *fast = PySequence_Fast(seq, "feed_block: kernels must be a sequence of Kernel");
    if (fast == NULL)
        return NULL;
    Py_ssize_t rings = PySequence_Fast_GET_SIZE(fast), marked = 0;
    Kernel **ks = PyMem_Malloc((rings > 0 ? rings : 1) * sizeof *ks);
    Py_ssize_t *counts = PyMem_Calloc(rings > 0 ? rings : 1, sizeof *counts);
    Ev *evs = NULL;
    Py_buffer rb, vb;
    int got_r = 0, got_v = 0;
    if (ks == NULL || counts == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    /* Our own references: another thread may empty the list while this one has no GIL. */
    for (Py_ssize_t k = 0; k < rings; k++) {
        PyObject *o = PySequence_Fast_GET_ITEM(fast, k);
        if (kernel_usable(o) < 0)
            goto done;
        ks[k] = (Kernel *)Py_NewRef(o);
        ks[k]->busy = 1;  /* a kernel listed twice is busy at its second entry: refused */
        marked++;
    }
    if (get_block(ro, &rb, rings, "ranges") < 0)
        goto done;
    got_r = 1;
    if (get_block(vo, &vb, rings, "variances") < 0)
        goto done;
    got_v = 1;
    Py_ssize_t n = rb.shape[1];
    if (vb.shape[1] != n) {
        PyErr_Format(PyExc_ValueError, "ranges and variances must have the same shape, got (%zd, %zd) and (%zd, %zd)",
                     rings, n, rings, vb.shape[1]);
        goto done;
    }
    /* Room for an event at every sample (a step makes at most one), taken before any
     * state changes, so that running out of memory leaves every stream as it was. */
    if (n > 0 && rings > 0) {
        if (n > PY_SSIZE_T_MAX / (Py_ssize_t)sizeof(Ev) / rings
            || (evs = PyMem_RawMalloc((size_t)(rings * n) * sizeof(Ev))) == NULL) {
            PyErr_NoMemory();
            goto done;
        }
    }
    int failed = 0;
    const char *r = rb.buf, *v = vb.buf;
    Py_ssize_t rs0 = rb.strides[0], rs1 = rb.strides[1], vs0 = vb.strides[0], vs1 = vb.strides[1];
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < rings && n > 0; k++) {
        counts[k] = kernel_stream(ks[k], r + k * rs0, rs1, v + k * vs0, vs1, n, evs + k * n);
        if (counts[k] < 0) {
            counts[k] = 0;
            failed = 1;
            break;
        }
    }
    Py_END_ALLOW_THREADS
    if (failed) {
        PyErr_SetString(PyExc_RuntimeError, "feed_block: a kernel step failed");
        goto done;
    }
    for (Py_ssize_t k = 0; k < marked; k++)  /* idle again before any Python code runs */
        ks[k]->busy = 0;
    out = block_events(ks, rings, evs, n, counts);
done:
    for (Py_ssize_t k = 0; k < marked; k++)
        ks[k]->busy = 0;
    for (Py_ssize_t k = 0; k < marked; k++)
        Py_DECREF(ks[k]);
    if (got_r) PyBuffer_Release(&rb);
    if (got_v) PyBuffer_Release(&vb);
    PyMem_RawFree(evs);
    PyMem_Free(counts);
    PyMem_Free(ks);
    Py_DECREF(fast);
    return out;
}
