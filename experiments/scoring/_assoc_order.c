/* The canonical order of the points and the sorts of points and pairs (see _assoc.h). */

#include "_assoc.h"

ASSOC_INTERNAL THREAD_LOCAL int g_dim;
ASSOC_INTERNAL THREAD_LOCAL const double *g_xin;

/* LSD radix sort of records by the bytes lo_byte .. 7 of their key (see Rec, _assoc.h). */
ASSOC_INTERNAL int radix_sort(Rec *r, Py_ssize_t e, int lo_byte)
{
    if (e < 2) return 0;
    Py_ssize_t (*hist)[256] = PyMem_RawCalloc(8, sizeof(*hist));
    Rec *tmp = PyMem_RawMalloc(sizeof(Rec) * (size_t)e);
    if (!hist || !tmp) {
        PyMem_RawFree(hist);
        PyMem_RawFree(tmp);
        return -1;
    }
    for (Py_ssize_t i = 0; i < e; i++)
        for (int p = lo_byte; p < 8; p++) hist[p][(r[i].key >> (8 * p)) & 255]++;
    Rec *src = r, *dst = tmp;
    for (int p = lo_byte; p < 8; p++) {
        Py_ssize_t *h = hist[p], sum = 0;
        if (h[(src[0].key >> (8 * p)) & 255] == e) continue; /* one digit for all */
        for (int v = 0; v < 256; v++) {
            Py_ssize_t c = h[v];
            h[v] = sum;
            sum += c;
        }
        for (Py_ssize_t i = 0; i < e; i++) dst[h[(src[i].key >> (8 * p)) & 255]++] = src[i];
        Rec *t = src;
        src = dst;
        dst = t;
    }
    if (src != r) memcpy(r, src, sizeof(Rec) * (size_t)e);
    PyMem_RawFree(hist);
    PyMem_RawFree(tmp);
    return 0;
}

/* Order each run of records with equal high 32 key bits by cmp (insertion sort for
 * short runs, qsort for long ones: exact ties can make long runs). */
ASSOC_INTERNAL void sort_runs(Rec *r, Py_ssize_t e, int (*cmp)(const void *, const void *))
{
    for (Py_ssize_t i = 0; i < e;) {
        Py_ssize_t j = i + 1;
        while (j < e && (r[j].key >> 32) == (r[i].key >> 32)) j++;
        if (j - i > 32) {
            qsort(r + i, (size_t)(j - i), sizeof(Rec), cmp);
        } else {
            for (Py_ssize_t t = i + 1; t < j; t++) {
                Rec x = r[t];
                Py_ssize_t u = t - 1;
                while (u >= i && cmp(&r[u], &x) > 0) {
                    r[u + 1] = r[u];
                    u--;
                }
                r[u + 1] = x;
            }
        }
        i = j;
    }
}

/* (d, a, b) order of pair records (key = the bits of d >= +0.0, which order as d). */
ASSOC_INTERNAL int cmp_pair_rec(const void *pa, const void *pb)
{
    const Rec *x = pa, *y = pb;
    if (x->key != y->key) return x->key < y->key ? -1 : 1;
    if (x->a != y->a) return x->a < y->a ? -1 : 1;
    return (x->b > y->b) - (x->b < y->b);
}

/* Canonical order of point records (a = input index): coordinates, then index. */

ASSOC_INTERNAL int cmp_pt_rec(const void *pa, const void *pb)
{
    const Rec *x = pa, *y = pb;
    const double *u = g_xin + (Py_ssize_t)x->a * g_dim, *v = g_xin + (Py_ssize_t)y->a * g_dim;
    for (int c = 0; c < g_dim; c++) {
        if (u[c] < v[c]) return -1;
        if (u[c] > v[c]) return 1;
    }
    return (x->a > y->a) - (x->a < y->a);
}
