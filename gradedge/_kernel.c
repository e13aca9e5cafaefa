/* The compiled on-line kernel of the gradient, unscented and planar detectors.
 *
 * An exact port of the Python reference classes: gradedge.stream.Detector
 * (sample index, validity, gap/resume), GradientEdgeDetector (Eqs. 2-11, footnote 4,
 * the Eq. 1 check of a new track's third sample, both update rules) and
 * gradedge.planar.PlanarEdgeDetector, with gradedge.model.bound_parts and
 * plane_and_gradient written out operation for operation; and
 * gradedge.unscented.UnscentedGradientDetector._predict (the sigma-point moments) with
 * gradedge.eigen3 (the 3x3 eigen-decomposition: a closed form, and LAPACK dsyevd's
 * path where eigenvalues coincide), with no call back into Python.
 *
 * Events and per-sample traces are bit-identical to the Python path: see _kernel.h
 * for the arithmetic this needs.
 *
 * This file: the module, the Kernel type and the stream; the detectors' steps are in
 * _kernel_gradient.c, _kernel_unscented.c (with _kernel_eigen3.c and _kernel_eigen3_ql.c)
 * and _kernel_planar.c, the multi-ring block call in _kernel_block.c (see _kernel.h).
 *
 * Plain CPython C API; arrays through the buffer protocol (float64 in, float64 and
 * int8 traces out), so there is no build dependency on numpy.
 */
#include "_kernel.h"

/* ---- module state: the Event class and the kind strings ------------------------ */
static PyObject *EventType = NULL;   /* gradedge.events.Event */
static PyObject *KIND_GRADIENT = NULL, *KIND_GAP = NULL, *KIND_RESUME = NULL;
/* Event's fields in order; event_direct: build an Event as its dataclass __init__
 * does (object.__new__, then object.__setattr__ per field) without the Python frame.
 * Only while Event is the plain frozen dataclass with these fields and no
 * __post_init__ (checked at import); else the class is called. */
static const char *FIELD_NAMES[9] = {"index", "kind", "D", "gate", "range", "last_index", "last_range",
                                     "next_index", "next_range"};
static PyObject *FIELDS[9];
static PyObject *EMPTY_TUPLE = NULL;
static int event_direct = 0;
static PyTypeObject KernelType;  /* defined below, with its methods */

/* A Kernel in a running block (_kernel_block.c) is changed without the GIL: nothing else may touch it. */
static inline int check_idle(Kernel *self)
{
    if (self->busy) {
        PyErr_SetString(PyExc_RuntimeError, "this Kernel is in a running block (feed_block or Block)");
        return -1;
    }
    return 0;
}

/* ---- gradedge.stream.Detector: the stream ------------------------------------- */

static inline void reset_track(Kernel *s)
{
    if (s->planar) reset_planar_track(s); else reset_gradient_track(s);
}

static void reset_stream(Kernel *s)
{
    s->k = 0;
    s->prev_valid = 0;
    s->has_last = 0;
    s->last_k = 0;
    s->last_z = 0.0;
    reset_track(s);
}

/* _step on floats: the event (kind EV_NONE for None) and the trace row. */
static inline int step(Kernel *s, double z, double var, Ev *ev, Row *row)
{
    long long k = s->k;
    s->k++;
    if (!(s->range_min <= z && z <= s->range_max && z < INFINITY && 0.0 < var && var < INFINITY)) {
        int kind = EV_NONE;
        if (s->prev_valid) {
            kind = EV_GAP;
            ev->kind = EV_GAP;
            ev->index = k;
            ev->range = z;
            ev->has_last = s->has_last;
            ev->last_index = s->last_k;
            ev->last_range = s->last_z;
            ev->has_next = 0;
        }
        s->prev_valid = 0;
        reset_track(s);
        no_gate(row);
        return kind;
    }
    int resume = !s->prev_valid && k > 0;
    int kind = s->planar ? planar_track(s, k, z, var, ev, row) : gradient_track(s, k, z, var, ev, row);
    if (kind == EV_ERROR)
        return EV_ERROR;
    s->prev_valid = 1;
    s->has_last = 1;
    s->last_k = k;
    s->last_z = z;
    if (kind == EV_NONE && resume) {
        kind = EV_RESUME;
        ev->kind = EV_RESUME;
        ev->index = k;
        ev->range = z;
        ev->has_last = 0;
        ev->has_next = 1;
        ev->next_index = k;
        ev->next_range = z;
    }
    return kind;
}

/* Event(index, kind, D, gate, range, last_index, last_range, next_index, next_range) */
static PyObject *make_event(Kernel *s, int kind, const Ev *ev)
{
    PyObject *args[9] = {NULL};
    PyObject *result = NULL;
    args[0] = PyLong_FromLongLong(ev->index);
    args[1] = kind == EV_GRADIENT ? KIND_GRADIENT : kind == EV_GAP ? KIND_GAP : KIND_RESUME;
    Py_INCREF(args[1]);
    args[2] = kind == EV_GRADIENT ? PyFloat_FromDouble(ev->D) : Py_NewRef(Py_None);
    args[3] = Py_NewRef(s->gate_obj);
    args[4] = PyFloat_FromDouble(ev->range);
    args[5] = ev->has_last ? PyLong_FromLongLong(ev->last_index) : Py_NewRef(Py_None);
    args[6] = ev->has_last ? PyFloat_FromDouble(ev->last_range) : Py_NewRef(Py_None);
    args[7] = ev->has_next ? PyLong_FromLongLong(ev->next_index) : Py_NewRef(Py_None);
    args[8] = ev->has_next ? PyFloat_FromDouble(ev->next_range) : Py_NewRef(Py_None);
    for (int j = 0; j < 9; j++)
        if (args[j] == NULL) goto done;
    if (!event_direct) {
        result = PyObject_Vectorcall(EventType, args, 9, NULL);
        goto done;
    }
    result = PyBaseObject_Type.tp_new((PyTypeObject *)EventType, EMPTY_TUPLE, NULL);
    if (result == NULL)
        goto done;
    for (int j = 0; j < 9; j++) {
        if (PyObject_GenericSetAttr(result, FIELDS[j], args[j]) < 0) {
            Py_CLEAR(result);
            goto done;
        }
    }
done:
    for (int j = 0; j < 9; j++)
        Py_XDECREF(args[j]);
    return result;
}

/* ---- the Python type ----------------------------------------------------------- */

static int Kernel_init(Kernel *self, PyObject *args, PyObject *kwds)
{
    static char *kwlist[] = {"kind", "c1", "c2", "gate", "sqrt_gate", "range_min", "range_max", "update", NULL};
    const char *kind, *update = "both";
    double c1, c2, gate, sqrt_gate, range_min, range_max;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "sdddddd|s", kwlist, &kind, &c1, &c2, &gate, &sqrt_gate,
                                     &range_min, &range_max, &update) || check_idle(self) < 0)
        return -1;
    self->unscented = 0;
    if (strcmp(kind, "gradient") == 0) self->planar = 0;
    else if (strcmp(kind, "planar") == 0) self->planar = 1;
    else if (strcmp(kind, "unscented") == 0) {
        self->planar = 0;
        self->unscented = 1;
    }
    else {
        PyErr_Format(PyExc_ValueError, "kind must be 'gradient', 'planar' or 'unscented', got '%s'", kind);
        return -1;
    }
    if (strcmp(update, "both") == 0) self->nearer = 0;
    else if (strcmp(update, "nearer") == 0) self->nearer = 1;
    else {
        PyErr_Format(PyExc_ValueError, "update must be 'nearer' or 'both', got '%s'", update);
        return -1;
    }
    self->c1 = c1; self->c2 = c2; self->gate = gate; self->sqrt_gate = sqrt_gate;
    self->range_min = range_min; self->range_max = range_max;
    Py_XSETREF(self->gate_obj, PyFloat_FromDouble(gate));
    if (self->gate_obj == NULL)
        return -1;
    reset_stream(self);
    return 0;
}

static void Kernel_dealloc(Kernel *self)
{
    Py_XDECREF(self->gate_obj);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* A Kernel made by __new__ without __init__ has no configuration. */
static inline int check_ready(Kernel *self)
{
    if (self->gate_obj == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "Kernel.__init__ was not called");
        return -1;
    }
    return check_idle(self);
}

int kernel_usable(PyObject *o)
{
    if (!Py_IS_TYPE(o, &KernelType)) {
        PyErr_Format(PyExc_TypeError, "feed_block takes a sequence of Kernel, got %R", (PyObject *)Py_TYPE(o));
        return -1;
    }
    return check_ready((Kernel *)o);
}

Py_ssize_t kernel_stream(Kernel *s, const char *r, Py_ssize_t rs, const char *v, Py_ssize_t vs, Py_ssize_t n,
                         Ev *out)
{
    Py_ssize_t count = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        Row row;
        int kind = step(s, *(const double *)(r + i * rs), *(const double *)(v + i * vs), &out[count], &row);
        if (kind == EV_ERROR)
            return -1;
        if (kind != EV_NONE) {
            out[count].kind = kind;
            count++;
        }
    }
    return count;
}

PyObject *kernel_event(Kernel *s, const Ev *ev)
{
    return make_event(s, ev->kind, ev);
}

/* Build the event of a step and append it to ``events``; -1 with an exception set. */
static int append_event(Kernel *self, int kind, Ev *ev, PyObject *events)
{
    PyObject *e = make_event(self, kind, ev);
    if (e == NULL)
        return -1;
    int rc = PyList_Append(events, e);
    Py_DECREF(e);
    return rc;
}

static PyObject *Kernel_update(Kernel *self, PyObject *const *stack, Py_ssize_t nargs, PyObject *kwnames)
{
    PyObject *args[2] = {NULL, NULL};
    if (kwnames == NULL && nargs == 2) {
        args[0] = stack[0];
        args[1] = stack[1];
    } else {
        /* keywords as the Python method takes them: update(range, variance) */
        Py_ssize_t nkw = kwnames ? PyTuple_GET_SIZE(kwnames) : 0;
        if (nargs > 2) {
            PyErr_Format(PyExc_TypeError, "update() takes 2 arguments (range, variance), got %zd", nargs);
            return NULL;
        }
        for (Py_ssize_t j = 0; j < nargs; j++) args[j] = stack[j];
        for (Py_ssize_t j = 0; j < nkw; j++) {
            PyObject *key = PyTuple_GET_ITEM(kwnames, j);
            int slot = PyUnicode_CompareWithASCIIString(key, "range") == 0 ? 0
                     : PyUnicode_CompareWithASCIIString(key, "variance") == 0 ? 1 : -1;
            if (slot < 0 || args[slot] != NULL) {
                PyErr_Format(PyExc_TypeError, "update() got an unexpected or repeated keyword argument %R", key);
                return NULL;
            }
            args[slot] = stack[nargs + j];
        }
        if (args[0] == NULL || args[1] == NULL) {
            PyErr_SetString(PyExc_TypeError, "update() missing argument: takes (range, variance)");
            return NULL;
        }
    }
    double z, var;
    if (check_ready(self) < 0)
        return NULL;
    if (kernel_as_double(args[0], &z) < 0 || kernel_as_double(args[1], &var) < 0) {
        if (PyErr_ExceptionMatches(PyExc_TypeError) || PyErr_ExceptionMatches(PyExc_ValueError)) {
            PyErr_Clear();
            PyErr_Format(PyExc_ValueError, "range and variance must be numbers, got %R and %R", args[0], args[1]);
        }
        return NULL;
    }
    Ev ev;
    Row row;
    int kind = step(self, z, var, &ev, &row);
    if (kind == EV_ERROR)
        return NULL;
    if (kind == EV_NONE)
        Py_RETURN_NONE;
    return make_event(self, kind, &ev);
}

/* A C-contiguous buffer of n items of the given struct format ('d' or 'b'). */
static int get_vector(PyObject *o, Py_buffer *view, char fmt, Py_ssize_t itemsize, int writable, const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(o, view, flags) < 0)
        return -1;
    const char *f = view->format ? view->format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    if (view->ndim != 1 || view->itemsize != itemsize || f[0] != fmt || f[1] != '\0') {
        PyErr_Format(PyExc_ValueError, "%s must be a 1-D contiguous array of format '%c'", name, fmt);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *Kernel_feed(Kernel *self, PyObject *args)
{
    PyObject *ro, *vo;
    if (check_ready(self) < 0 || !PyArg_ParseTuple(args, "OO:feed", &ro, &vo))
        return NULL;
    Py_buffer rb, vb;
    if (get_vector(ro, &rb, 'd', 8, 0, "ranges") < 0)
        return NULL;
    if (get_vector(vo, &vb, 'd', 8, 0, "variances") < 0) {
        PyBuffer_Release(&rb);
        return NULL;
    }
    PyObject *events = NULL;
    Py_ssize_t n = rb.shape[0];
    if (vb.shape[0] != n) {
        PyErr_Format(PyExc_ValueError, "ranges and variances must have the same length, got %zd and %zd",
                     n, vb.shape[0]);
        goto done;
    }
    events = PyList_New(0);
    if (events == NULL)
        goto done;
    const double *r = rb.buf, *v = vb.buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        Ev ev;
        Row row;
        int kind = step(self, r[i], v[i], &ev, &row);
        if (kind == EV_ERROR) {
            Py_CLEAR(events);
            goto done;
        }
        if (kind != EV_NONE && append_event(self, kind, &ev, events) < 0) {
            Py_CLEAR(events);
            goto done;
        }
    }
done:
    PyBuffer_Release(&rb);
    PyBuffer_Release(&vb);
    return events;
}

/* run(ranges, variances, D, lower, upper, d_minus, d_plus, s_minus, s_plus, phase):
 * feed the samples and write each one's trace row; return the events. */
static PyObject *Kernel_run(Kernel *self, PyObject *args)
{
    PyObject *objs[10];
    if (check_ready(self) < 0)
        return NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO:run", &objs[0], &objs[1], &objs[2], &objs[3], &objs[4], &objs[5],
                          &objs[6], &objs[7], &objs[8], &objs[9]))
        return NULL;
    static const char *names[10] = {"ranges", "variances", "D", "lower", "upper", "d_minus", "d_plus",
                                    "s_minus", "s_plus", "phase"};
    Py_buffer b[10];
    int got = 0;
    PyObject *events = NULL;
    for (; got < 10; got++) {
        int is_phase = got == 9;
        if (get_vector(objs[got], &b[got], is_phase ? 'b' : 'd', is_phase ? 1 : 8, got >= 2, names[got]) < 0)
            goto done;
    }
    Py_ssize_t n = b[0].shape[0];
    for (int j = 1; j < 10; j++) {
        if (b[j].shape[0] != n) {
            PyErr_Format(PyExc_ValueError, "%s must have length %zd, got %zd", names[j], n, b[j].shape[0]);
            goto done;
        }
    }
    events = PyList_New(0);
    if (events == NULL)
        goto done;
    const double *r = b[0].buf, *v = b[1].buf;
    double *out[7];
    for (int j = 0; j < 7; j++) out[j] = b[j + 2].buf;
    signed char *phase = b[9].buf;
    for (Py_ssize_t i = 0; i < n; i++) {
        Ev ev;
        Row row;
        int kind = step(self, r[i], v[i], &ev, &row);
        if (kind == EV_ERROR) {
            Py_CLEAR(events);
            goto done;
        }
        for (int j = 0; j < 7; j++) out[j][i] = row.v[j];
        phase[i] = (signed char)row.phase;
        if (kind != EV_NONE && append_event(self, kind, &ev, events) < 0) {
            Py_CLEAR(events);
            goto done;
        }
    }
done:
    for (int j = 0; j < got; j++)
        PyBuffer_Release(&b[j]);
    return events;
}

static PyObject *Kernel_reset(Kernel *self, PyObject *Py_UNUSED(ignored))
{
    if (check_idle(self) < 0)
        return NULL;
    reset_stream(self);
    Py_RETURN_NONE;
}

static PyObject *Kernel_samples_seen(Kernel *self, void *Py_UNUSED(closure))
{
    return PyLong_FromLongLong(self->k);
}

static PyMethodDef Kernel_methods[] = {
    {"update", (PyCFunction)(void (*)(void))Kernel_update, METH_FASTCALL | METH_KEYWORDS,
     "update(range, variance) -> Event or None: take one sample."},
    {"feed", (PyCFunction)Kernel_feed, METH_VARARGS,
     "feed(ranges, variances) -> list of Event: take a chunk of float64 samples."},
    {"run", (PyCFunction)Kernel_run, METH_VARARGS,
     "run(ranges, variances, D, lower, upper, d_minus, d_plus, s_minus, s_plus, phase) -> list of Event:\n"
     "take the samples and write each one's trace into the float64 arrays and the int8 phase."},
    {"reset", (PyCFunction)Kernel_reset, METH_NOARGS, "reset(): forget the stream; the next sample is index 0."},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef Kernel_getset[] = {
    {"samples_seen", (getter)Kernel_samples_seen, NULL, "samples taken since the last reset", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "gradedge._kernel.Kernel",
    .tp_basicsize = sizeof(Kernel),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Kernel(kind, c1, c2, gate, sqrt_gate, range_min, range_max, update='both'):\n"
              "the state of one gradient ('gradient'), unscented ('unscented') or planar ('planar') detector stream.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernel_init,
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_methods = Kernel_methods,
    .tp_getset = Kernel_getset,
};

static PyMethodDef kernel_functions[] = {
    {"eigh3", kernel_eigh3, METH_VARARGS,
     "eigh3(solver, a00, a01, a02, a11, a12, a22): gradedge.eigen3.closed_form (solver 0) or\n"
     "tridiagonal_ql (1) as compiled (for the tests)."},
    {"unscented_predict", kernel_unscented_predict, METH_VARARGS,
     "unscented_predict(which, x, P, c1, c2): UnscentedGradientDetector._predict as compiled (for the tests)."},
    {"eigh3_pair", kernel_eigh3_pair, METH_VARARGS,
     "eigh3_pair(a, b): closed_form(*a), closed_form(*b) as compiled for two matrices at once (for the tests)."},
    {"unscented_predict_both", kernel_unscented_predict_both, METH_VARARGS,
     "unscented_predict_both(x_minus, P_minus, x_plus, P_plus, c1, c2): both bounds' _predict as compiled for\n"
     "one sample (for the tests)."},
    {"feed_block", kernel_feed_block, METH_VARARGS,
     "feed_block(kernels, ranges, variances) -> list of lists of Event: feed row k of the (rings, n) float64\n"
     "blocks to kernels[k], every row without the GIL; each row's events, as kernels[k].feed(row) returns them."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef kernel_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "gradedge._kernel",
    .m_doc = "Compiled on-line kernel of GradientEdgeDetector, UnscentedGradientDetector and PlanarEdgeDetector\n"
             "(exact port).",
    .m_size = -1,
    .m_methods = kernel_functions,
};

PyMODINIT_FUNC PyInit__kernel(void)
{
    PyObject *events = PyImport_ImportModule("gradedge.events");
    if (events == NULL)
        return NULL;
    EventType = PyObject_GetAttrString(events, "Event");
    Py_DECREF(events);
    if (EventType == NULL)
        return NULL;
    if (kernel_sample_init() < 0)
        return NULL;
    KIND_GRADIENT = PyUnicode_InternFromString("gradient");
    KIND_GAP = PyUnicode_InternFromString("gap");
    KIND_RESUME = PyUnicode_InternFromString("resume");
    if (!KIND_GRADIENT || !KIND_GAP || !KIND_RESUME)
        return NULL;
    EMPTY_TUPLE = PyTuple_New(0);
    if (EMPTY_TUPLE == NULL)
        return NULL;
    for (int j = 0; j < 9; j++)
        if ((FIELDS[j] = PyUnicode_InternFromString(FIELD_NAMES[j])) == NULL)
            return NULL;
    /* The direct construction holds while Event is a frozen dataclass whose fields are
     * exactly FIELDS, in order, with a __dict__ and no __post_init__. */
    event_direct = 0;
    PyObject *fields = PyObject_GetAttrString(EventType, "__dataclass_fields__");
    PyObject *params = PyObject_GetAttrString(EventType, "__dataclass_params__");
    PyObject *frozen = params ? PyObject_GetAttrString(params, "frozen") : NULL;
    PyErr_Clear();
    if (fields && PyDict_Check(fields) && PyDict_GET_SIZE(fields) == 9 && frozen == Py_True
        && ((PyTypeObject *)EventType)->tp_dictoffset != 0 && !PyObject_HasAttrString(EventType, "__post_init__")) {
        Py_ssize_t pos = 0, j = 0;
        PyObject *key, *value;
        event_direct = 1;
        while (PyDict_Next(fields, &pos, &key, &value)) {
            if (PyUnicode_Compare(key, FIELDS[j++]) != 0) event_direct = 0;
        }
        PyErr_Clear();
    }
    Py_XDECREF(fields);
    Py_XDECREF(params);
    Py_XDECREF(frozen);
    if (PyType_Ready(&KernelType) < 0)
        return NULL;
    PyObject *m = PyModule_Create(&kernel_module);
    if (m == NULL)
        return NULL;
    Py_INCREF(&KernelType);
    if (PyModule_AddObject(m, "Kernel", (PyObject *)&KernelType) < 0) {
        Py_DECREF(&KernelType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyType_Ready(&BlockType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    Py_INCREF(&BlockType);
    if (PyModule_AddObject(m, "Block", (PyObject *)&BlockType) < 0) {
        Py_DECREF(&BlockType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddIntConstant(m, "EVENT_DIRECT", event_direct) < 0
        || PyModule_AddIntConstant(m, "BLOCK_SHARED", kernel_block_shared) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
