/* gradedge._kernel: a sample as a double, read as gradedge.stream's Python path reads
 * it (stream._as_float), for Kernel.update. */
#include "_kernel.h"

static PyObject *CHECK_REAL = NULL;  /* gradedge.arrays.check_real */
static PyObject *REAL_TYPE = NULL;   /* gradedge.arrays.real_type */

int kernel_sample_init(void)
{
    PyObject *arrays = PyImport_ImportModule("gradedge.arrays");
    if (arrays == NULL)
        return -1;
    CHECK_REAL = PyObject_GetAttrString(arrays, "check_real");
    REAL_TYPE = PyObject_GetAttrString(arrays, "real_type");
    Py_DECREF(arrays);
    return CHECK_REAL == NULL || REAL_TYPE == NULL ? -1 : 0;
}

/* Types whose values gradedge.arrays.check_real has passed (np.float32, np.int64, ...):
   its verdict depends on the type alone, so each is asked once, not at every sample. */
#define REAL_TYPE_CACHE 16
static PyTypeObject *REAL_TYPES[REAL_TYPE_CACHE];
static int n_real_types = 0;

static int known_real_type(PyTypeObject *t)
{
    for (int i = 0; i < n_real_types; i++)
        if (REAL_TYPES[i] == t)
            return 1;
    return 0;
}

/* float(obj) as Detector._step does it (stream._as_float): 0 on success, -1 with the
   exception set.  An exact float is read at once; a float subclass (numpy's float64) or
   an int (not a bool) goes to float() as before; anything else must pass
   gradedge.arrays.check_real first, as on the Python path: float() would read a bool
   as 1 m and a string "5" as 5 m. */
int kernel_as_double(PyObject *o, double *out)
{
    if (PyFloat_CheckExact(o)) {
        *out = PyFloat_AS_DOUBLE(o);
        return 0;
    }
    if (!PyFloat_Check(o) && !(PyLong_Check(o) && !PyBool_Check(o)) && !known_real_type(Py_TYPE(o))) {
        PyObject *ok = PyObject_CallFunction(CHECK_REAL, "sO", "a sample", o);
        if (ok == NULL)
            return -1;
        Py_DECREF(ok);
        if (n_real_types < REAL_TYPE_CACHE) {
            PyObject *by_type = PyObject_CallFunctionObjArgs(REAL_TYPE, (PyObject *)Py_TYPE(o), NULL);
            if (by_type == NULL)
                return -1;
            int yes = PyObject_IsTrue(by_type);
            Py_DECREF(by_type);
            if (yes < 0)
                return -1;
            if (yes) {
                Py_INCREF(Py_TYPE(o));
                REAL_TYPES[n_real_types++] = Py_TYPE(o);
            }
        }
    }
    PyObject *f = PyNumber_Float(o);
    if (f == NULL) {
        /* An integer beyond the float range is an out-of-range sample (invalid, as the
           Python path reads it): ±inf by its sign, never an exception. */
        if (!PyErr_ExceptionMatches(PyExc_OverflowError))
            return -1;
        PyErr_Clear();
        PyObject *zero = PyLong_FromLong(0);
        if (zero == NULL)
            return -1;
        int positive = PyObject_RichCompareBool(o, zero, Py_GT);
        Py_DECREF(zero);
        if (positive < 0)
            return -1;
        *out = positive ? INFINITY : -INFINITY;
        return 0;
    }
    *out = PyFloat_AS_DOUBLE(f);
    Py_DECREF(f);
    return 0;
}
