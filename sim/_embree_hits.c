/* gradedge.sim._embree_hits: the embree backend's float64 re-intersection, compiled
 * (optional; setup.py builds it from EMBREE_SOURCES, gradedge.sim.embree_backend calls it).
 *
 * finish(planes, geom_offset, geom_object, geom, prim, origins, directions, lengths,
 *        distance, object_id, normal)
 *
 * One pass over the n rays Embree has cast (its geomID and primID, int32, -1 a miss):
 * the triangle is planes[geom_offset[geom] + prim], a row of 9 float64 (its unnormalised
 * normal n = (v1 - v0) x (v2 - v0), its vertex v0, its unit normal), and the distance is
 * t = n.(v0 - o) / n.d on that plane; 0 < t <= length and finite is a hit of object
 * geom_object[geom], with the unit normal turned towards the ray's start, else a miss
 * (inf, -1, NaN).  origins and lengths hold one entry for every ray, or one for all.
 * geom_offset and geom_object have one entry per geometry and a last one for geomID -1;
 * an id outside them (or a triangle outside planes) is a ValueError.
 *
 * Exactness.  This is numpy's code of gradedge.sim.embree_backend.finish_numpy, which
 * stays the reference, operation for operation: each dot product of three is summed
 * (x0 y0 + x2 y2) + x1 y1, the order numpy's einsum("ij,ij->i") sums three products
 * in (the backend's first float64 version used einsum; tests/fixtures/embree_hits.npz
 * pins its output), and the unit normal is multiplied by -1.0 or 1.0.  Build with
 * -ffp-contract=off and never -ffast-math (setup.py; the source refuses to compile
 * under it).
 *
 * Plain CPython C API, no numpy headers: arrays come through the buffer protocol.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

#if defined(__FAST_MATH__)
#error "gradedge.sim._embree_hits must not be compiled with -ffast-math: it mirrors numpy's arithmetic"
#endif

/* A C-contiguous buffer of float64 ('d'), int64 ('q') or int32 ('i'). */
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
    else ok = b->itemsize == 4 && (f[0] == 'i' || (f[0] == 'l' && sizeof(long) == 4)) && f[1] == '\0';
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s must be a contiguous %s buffer", name,
                     kind == 'd' ? "float64" : kind == 'q' ? "int64" : "int32");
        PyBuffer_Release(b);
        b->obj = NULL;
        return -1;
    }
    return 0;
}

static Py_ssize_t n_items(const Py_buffer *b) { return b->len / b->itemsize; }

enum { PLANES, GOFF, GOBJ, GEOM, PRIM, ORIG, DIRS, LENS, DIST, OBJ, NORM, NBUF };

static PyObject *py_finish(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *o[NBUF];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOO", &o[PLANES], &o[GOFF], &o[GOBJ], &o[GEOM], &o[PRIM], &o[ORIG],
                          &o[DIRS], &o[LENS], &o[DIST], &o[OBJ], &o[NORM]))
        return NULL;
    static const char kinds[NBUF] = {'d', 'q', 'q', 'i', 'i', 'd', 'd', 'd', 'd', 'q', 'd'};
    static const char *names[NBUF] = {"planes", "geom_offset", "geom_object", "geom", "prim", "origins",
                                      "directions", "lengths", "distance", "object_id", "normal"};
    Py_buffer b[NBUF];
    int got = 0;
    for (; got < NBUF; got++)
        if (get_buf(o[got], &b[got], kinds[got], got >= DIST, names[got]) < 0) break;
    PyObject *result = NULL;
    if (got < NBUF) goto done;
    const Py_ssize_t n = n_items(&b[GEOM]), n_tri = n_items(&b[PLANES]) / 9, n_geom = n_items(&b[GOFF]);
    const Py_ssize_t n_orig = n_items(&b[ORIG]) / 3, n_len = n_items(&b[LENS]);
    if (n_items(&b[PLANES]) != 9 * n_tri || n_items(&b[GOBJ]) != n_geom || n_items(&b[PRIM]) != n ||
        n_items(&b[DIRS]) != 3 * n || n_items(&b[ORIG]) != 3 * n_orig || !(n_orig == 1 || n_orig == n) ||
        !(n_len == 1 || n_len == n) || n_items(&b[DIST]) != n || n_items(&b[OBJ]) != n ||
        n_items(&b[NORM]) != 3 * n) {
        PyErr_SetString(PyExc_ValueError, "finish: inconsistent array sizes");
        goto done;
    }
    const double *planes = b[PLANES].buf, *orig = b[ORIG].buf, *dirs = b[DIRS].buf, *lens = b[LENS].buf;
    const int64_t *goff = b[GOFF].buf, *gobj = b[GOBJ].buf;
    const int32_t *geom = b[GEOM].buf, *prim = b[PRIM].buf;
    double *dist = b[DIST].buf, *normal = b[NORM].buf;
    int64_t *obj = b[OBJ].buf;
    const Py_ssize_t o_step = n_orig == 1 ? 0 : 3, l_step = n_len == 1 ? 0 : 1;
    Py_ssize_t bad = -1;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        double t = NAN, den = 0.0;
        const double *P = NULL;
        const int32_t g = geom[i];
        if (g >= 0) {
            if (g >= n_geom - 1) { bad = i; break; } /* the table's last entry is the miss's */
            const int64_t tri = goff[g] + (int64_t)prim[i];
            if (prim[i] < 0 || tri < 0 || tri >= n_tri) { bad = i; break; }
            P = planes + 9 * tri;
            const double *d = dirs + 3 * i, *q = orig + o_step * i;
            den = (P[0] * d[0] + P[2] * d[2]) + P[1] * d[1];
            const double w0 = P[3] - q[0], w1 = P[4] - q[1], w2 = P[5] - q[2];
            t = ((P[0] * w0 + P[2] * w2) + P[1] * w1) / den;
        }
        double *nv = normal + 3 * i;
        if (P != NULL && isfinite(t) && t > 0.0 && t <= lens[l_step * i]) {
            const double s = den > 0.0 ? -1.0 : 1.0; /* face the ray's start, as PyBullet does */
            dist[i] = t;
            obj[i] = gobj[g];
            nv[0] = P[6] * s;
            nv[1] = P[7] * s;
            nv[2] = P[8] * s;
        } else {
            dist[i] = INFINITY;
            obj[i] = -1;
            nv[0] = nv[1] = nv[2] = NAN;
        }
    }
    Py_END_ALLOW_THREADS
    if (bad >= 0) {
        PyErr_Format(PyExc_ValueError, "finish: ray %zd names geometry %d, primitive %d, not in the table", bad,
                     (int)geom[bad], (int)prim[bad]);
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    for (int k = 0; k < got; k++)
        if (b[k].obj) PyBuffer_Release(&b[k]);
    return result;
}

static PyMethodDef embree_hits_methods[] = {
    {"finish", py_finish, METH_VARARGS,
     "finish(planes, geom_offset, geom_object, geom, prim, origins, directions, lengths, distance, object_id, "
     "normal) -> None.\n\ngradedge.sim.embree_backend.finish_numpy compiled, its outputs written to distance "
     "(n,), object_id (n,) and normal (n, 3)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef embree_hits_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "gradedge.sim._embree_hits",
    .m_doc = "The embree backend's float64 re-intersection of the triangles Embree picked (exact port of "
             "gradedge.sim.embree_backend.finish_numpy).",
    .m_size = -1,
    .m_methods = embree_hits_methods,
};

PyMODINIT_FUNC PyInit__embree_hits(void) { return PyModule_Create(&embree_hits_module); }
