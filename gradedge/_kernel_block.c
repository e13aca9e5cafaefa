/* gradedge._kernel: the streams of a multi-beam block in one call, on one or more threads.
 *
 * gradedge.multiring.RingStreams keeps one detector per ring and feeds them a block of
 * columns at a time.  Fed ring by ring, each ring is a Python call (a few µs: as much as
 * a hundred samples' work), and the kernel holds the GIL throughout, so threads over the
 * rings share one core.  Here row k of the (rings, n) float64 ranges and variances goes
 * to kernels[k] and the samples run with the GIL released (the stream, _kernel.c's step,
 * calls no Python), their events kept as plain numbers (Ev) and made Event objects once
 * the GIL is back.  Each row's events are the ones kernels[k].feed(row) returns, in
 * order, from the same states: rings are independent streams, so running them one
 * after another, or on different threads, is running them as they arrive.
 *
 *   feed_block(kernels, ranges, variances)  every ring in the calling thread;
 *   Block(kernels, ranges, variances)       the same work shared among threads: any
 *       thread's share() takes rings one at a time until none is left (a thread that
 *       starts late takes fewer: the work balances itself whatever the rings cost), and
 *       run() takes its own share, waits for the rings others took, and returns the
 *       events of them all.  So the thread that waits for the result never waits for a
 *       hand-off back: a block costs one wake-up of the helpers, which their share hides.
 *
 * A ring is claimed by exactly one thread (an atomic counter), its events written to the
 * ring's own slots; run() reads them after every ring's done count (release/acquire), so
 * the states and events a helper wrote are visible to it.  Without GCC-style atomics
 * (MSVC) share() does nothing and run() every ring: the same events, on one thread.
 *
 * While a block runs its kernels are marked busy: another thread's update, feed, run,
 * reset, __init__ or block on one of them raises RuntimeError instead of racing it.  The
 * kernels are held (a reference each) and the blocks' buffers exported until run() ends,
 * so neither can go away under it.
 */
#include "_kernel.h"

#if defined(__GNUC__) && !defined(_WIN32)
#include <sched.h>
#define BLOCK_SHARED 1
#define CLAIM(p) __atomic_fetch_add((p), 1, __ATOMIC_RELAXED)
#define MARK_DONE(p) __atomic_fetch_add((p), 1, __ATOMIC_RELEASE)
#define DONE(p) __atomic_load_n((p), __ATOMIC_ACQUIRE)
#else
#define BLOCK_SHARED 0
#define CLAIM(p) ((*(p))++)
#define MARK_DONE(p) ((*(p))++)
#define DONE(p) (*(p))
#endif

const int kernel_block_shared = BLOCK_SHARED;

typedef struct {
    PyObject_HEAD
    Py_ssize_t rings, n, held;  /* held: kernels referenced and marked busy */
    Kernel **ks;
    Py_buffer rb, vb;
    int got_r, got_v;
    Ev *evs;                    /* ring k's events at evs[k * n], counts[k * COUNT_STRIDE] of them */
    Py_ssize_t *counts;
    int failed;                 /* a step returned EV_ERROR (no kind does today) */
    int open;                   /* set up and not yet run */
    /* Rings claimed, rings finished (atomic across threads), each on a cache line of its
     * own: the fields above are read by every thread, and a line that another core keeps
     * writing would be a miss at every read. */
    char pad0[64];
    Py_ssize_t next;
    char pad1[64 - sizeof(Py_ssize_t)];
    Py_ssize_t done;
    char pad2[64 - sizeof(Py_ssize_t)];
} Block;

/* One count per cache line, for the same reason: neighbouring rings run on different cores. */
#define COUNT_STRIDE (64 / (Py_ssize_t)sizeof(Py_ssize_t))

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

static void unmark(Block *b)
{
    for (Py_ssize_t k = 0; k < b->held; k++)
        b->ks[k]->busy = 0;
}

/* Give everything back (idempotent): the kernels idle and released, the buffers, the memory. */
static void block_release(Block *b)
{
    unmark(b);
    for (Py_ssize_t k = 0; k < b->held; k++)
        Py_DECREF(b->ks[k]);
    b->held = 0;
    if (b->got_r) PyBuffer_Release(&b->rb);
    if (b->got_v) PyBuffer_Release(&b->vb);
    b->got_r = b->got_v = 0;
    PyMem_RawFree(b->evs);
    PyMem_Free(b->counts);
    PyMem_Free(b->ks);
    b->evs = NULL;
    b->counts = NULL;
    b->ks = NULL;
    b->open = 0;
}

/* Check the call and take what the block needs; -1 with an exception set (and nothing held). */
static int block_setup(Block *b, PyObject *seq, PyObject *ro, PyObject *vo)
{
    PyObject *fast = PySequence_Fast(seq, "kernels must be a sequence of Kernel");
    if (fast == NULL)
        return -1;
    Py_ssize_t rings = PySequence_Fast_GET_SIZE(fast);
    b->rings = rings;
    b->ks = PyMem_Malloc((rings > 0 ? rings : 1) * sizeof *b->ks);
    b->counts = PyMem_Calloc((rings > 0 ? rings : 1) * COUNT_STRIDE, sizeof *b->counts);
    if (b->ks == NULL || b->counts == NULL) {
        PyErr_NoMemory();
        goto fail;
    }
    /* Our own references: another thread may empty the list while this one has no GIL. */
    for (Py_ssize_t k = 0; k < rings; k++) {
        PyObject *o = PySequence_Fast_GET_ITEM(fast, k);
        if (kernel_usable(o) < 0)
            goto fail;
        b->ks[k] = (Kernel *)Py_NewRef(o);
        b->ks[k]->busy = 1;  /* a kernel listed twice is busy at its second entry: refused */
        b->held++;
    }
    if (get_block(ro, &b->rb, rings, "ranges") < 0)
        goto fail;
    b->got_r = 1;
    if (get_block(vo, &b->vb, rings, "variances") < 0)
        goto fail;
    b->got_v = 1;
    b->n = b->rb.shape[1];
    if (b->vb.shape[1] != b->n) {
        PyErr_Format(PyExc_ValueError, "ranges and variances must have the same shape, got (%zd, %zd) and (%zd, %zd)",
                     rings, b->n, rings, b->vb.shape[1]);
        goto fail;
    }
    /* Room for an event at every sample (a step makes at most one), taken before any
     * state changes, so that running out of memory leaves every stream as it was. */
    if (b->n > 0 && rings > 0) {
        if (b->n > PY_SSIZE_T_MAX / (Py_ssize_t)sizeof(Ev) / rings
            || (b->evs = PyMem_RawMalloc((size_t)(rings * b->n) * sizeof(Ev))) == NULL) {
            PyErr_NoMemory();
            goto fail;
        }
    }
    Py_DECREF(fast);
    b->next = b->done = 0;
    b->failed = 0;
    b->open = 1;
    return 0;
fail:
    Py_DECREF(fast);
    block_release(b);
    return -1;
}

/* Without the GIL: take rings until none is left. */
static void block_work(Block *b)
{
    /* locals: the atomics below are barriers that would have b's fields read again */
    const char *r = b->rb.buf, *v = b->vb.buf;
    Py_ssize_t rs0 = b->rb.strides[0], rs1 = b->rb.strides[1], vs0 = b->vb.strides[0], vs1 = b->vb.strides[1];
    Py_ssize_t rings = b->rings, n = b->n;
    Kernel **ks = b->ks;
    Ev *evs = b->evs;
    Py_ssize_t *counts = b->counts;
    for (;;) {
        Py_ssize_t k = CLAIM(&b->next);
        if (k >= rings)
            break;
        Py_ssize_t c = n > 0 ? kernel_stream(ks[k], r + k * rs0, rs1, v + k * vs0, vs1, n, evs + k * n) : 0;
        if (c < 0) {
            b->failed = 1;  /* read by run() after the done count below */
            c = 0;
        }
        counts[k * COUNT_STRIDE] = c;
        MARK_DONE(&b->done);
    }
}

/* The events of the rows as a list of lists, every kernel idle again; NULL with an
 * exception set.  With the GIL, every ring done. */
static PyObject *block_finish(Block *b)
{
    unmark(b);  /* before any Python code runs (an Event class of one's own, say) */
    if (b->failed) {
        PyErr_SetString(PyExc_RuntimeError, "a kernel step failed in a block");
        return NULL;
    }
    PyObject *out = PyList_New(b->rings);
    if (out == NULL)
        return NULL;
    for (Py_ssize_t k = 0; k < b->rings; k++) {
        Py_ssize_t count = b->counts[k * COUNT_STRIDE];
        PyObject *row = PyList_New(count);
        if (row == NULL)
            goto fail;
        PyList_SET_ITEM(out, k, row);
        for (Py_ssize_t j = 0; j < count; j++) {
            PyObject *e = kernel_event(b->ks[k], &b->evs[k * b->n + j]);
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
    PyObject *seq, *ro, *vo;
    Block b;
    (void)self;
    if (!PyArg_ParseTuple(args, "OOO:feed_block", &seq, &ro, &vo))
        return NULL;
    memset(&b, 0, sizeof b);  /* a plain struct here: block_* never touch its object header */
    if (block_setup(&b, seq, ro, vo) < 0)
        return NULL;
    Py_BEGIN_ALLOW_THREADS
    block_work(&b);
    Py_END_ALLOW_THREADS
    PyObject *out = block_finish(&b);
    block_release(&b);
    return out;
}

/* ---- the Python type Block ------------------------------------------------------- */

static PyObject *Block_new(PyTypeObject *type, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"kernels", "ranges", "variances", NULL};
    PyObject *seq, *ro, *vo;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "OOO:Block", kwlist, &seq, &ro, &vo))
        return NULL;
    Block *b = (Block *)type->tp_alloc(type, 0);
    if (b == NULL)
        return NULL;
    if (block_setup(b, seq, ro, vo) < 0) {
        Py_DECREF(b);
        return NULL;
    }
    return (PyObject *)b;
}

static void Block_dealloc(Block *b)
{
    /* Only when no share() or run() is in progress: each holds a reference. */
    block_release(b);
    Py_TYPE(b)->tp_free((PyObject *)b);
}

static PyObject *Block_share(Block *b, PyObject *Py_UNUSED(ignored))
{
    /* Once run() has given the events out there is nothing to take; a share() already
     * past this test claims nothing then either: run() ended after every ring was done. */
    if (BLOCK_SHARED && b->open) {
        Py_BEGIN_ALLOW_THREADS
        block_work(b);
        Py_END_ALLOW_THREADS
    }
    Py_RETURN_NONE;
}

static PyObject *Block_run(Block *b, PyObject *Py_UNUSED(ignored))
{
    if (!b->open) {
        PyErr_SetString(PyExc_RuntimeError, "this Block has run already");
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    block_work(b);
#if BLOCK_SHARED
    /* The rings other threads took are at most one each now: wait for them here, with
     * the GIL released, rather than sleep on a queue (a wake-up costs tens of µs). */
    while (DONE(&b->done) < b->rings)
        sched_yield();
#endif
    Py_END_ALLOW_THREADS
    PyObject *out = block_finish(b);
    block_release(b);
    return out;
}

static PyMethodDef Block_methods[] = {
    {"share", (PyCFunction)Block_share, METH_NOARGS,
     "share(): run rings of the block not yet taken, in this thread, without the GIL; None."},
    {"run", (PyCFunction)Block_run, METH_NOARGS,
     "run() -> list of lists of Event: run the rings left, wait for those other threads took,\n"
     "and return every ring's events (once)."},
    {NULL, NULL, 0, NULL},
};

PyTypeObject BlockType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "gradedge._kernel.Block",
    .tp_basicsize = sizeof(Block),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Block(kernels, ranges, variances): feed_block's work, shared among the threads that call share(),\n"
              "its events from run().",
    .tp_new = Block_new,
    .tp_dealloc = (destructor)Block_dealloc,
    .tp_methods = Block_methods,
};
