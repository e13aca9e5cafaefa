/* The exact search of one cluster: bitset cliques, tightest first (association's
 * gradedge.experiments.scoring.cliques, operation for operation; see _assoc.h). */

#include "_assoc.h"

static inline int lowest(const word *p, int W)
{
    for (int i = 0; i < W; i++)
        if (p[i]) return i * 64 + ctz64(p[i]);
    return -1;
}


/* One search node against the budget; 0 (and overflow set) past it. */
static inline int node(Search *s)
{
    if (++s->nodes > s->limit) {
        s->overflow = 1;
        return 0;
    }
    return 1;
}

/* Greedy sequential colouring of p (cliques._colour_order): each class takes the
 * lowest uncoloured vertex, then the lowest one adjacent to none in the class.  Writes
 * the vertices in class order with their class numbers (1, 2, ...) to the level's
 * ord_v / ord_c; returns how many. */
static int colour_order(Search *s, const word *adj, const word *p, int level)
{
    int W = s->W, m = 0, c = 0, uw = 0;
    int *ov = s->ord_v + (size_t)level * s->n, *oc = s->ord_c + (size_t)level * s->n;
    word *u = s->tmp_u, *q = s->tmp_q;
    memcpy(u, p, sizeof(word) * (size_t)W);
    for (;;) {
        while (uw < W && !u[uw]) uw++;
        if (uw == W) return m;
        c++;
        /* Words of u below uw are empty, so q below uw never matters. */
        memcpy(q + uw, u + uw, sizeof(word) * (size_t)(W - uw));
        int qw = uw;
        for (;;) {
            while (qw < W && !q[qw]) qw++;
            if (qw == W) break;
            int v = qw * 64 + ctz64(q[qw]);
            word bit = (word)1 << (v & 63);
            u[qw] &= ~bit;
            q[qw] &= ~bit;
            const word *av = adj + (size_t)v * W;
            for (int i = qw; i < W; i++) q[i] &= ~av[i];
            ov[m] = v;
            oc[m] = c;
            m++;
        }
    }
}

/* Whether the features of p come from at least need poses: the lowest vertex not of
 * a pose found so far, pose after pose.  ex[i] (i >= wi) holds the vertices of the
 * poses found, and wi only grows, so no word of ex is read before it is written. */
static int spans(Search *s, const word *p, int need)
{
    int W = s->W, wi = 0;
    word *ex = s->tmp_ex;
    for (int got = 0; got < need; got++) {
        if (got == 0) {
            while (wi < W && !p[wi]) wi++;
            if (wi == W) return 0;
            const word *m = s->pmask + (size_t)s->vpose[wi * 64 + ctz64(p[wi])] * W;
            for (int i = wi; i < W; i++) ex[i] = m[i];
        } else {
            while (wi < W && !(p[wi] & ~ex[wi])) wi++;
            if (wi == W) return 0;
            const word *m = s->pmask + (size_t)s->vpose[wi * 64 + ctz64(p[wi] & ~ex[wi])] * W;
            for (int i = wi; i < W; i++) ex[i] |= m[i];
        }
    }
    return 1;
}

/* Whether p (level `level`, destroyed) holds a need-clique of adj (cliques._exists):
 * refused at once when p's features come from fewer than need poses; else branch on
 * the vertices in reverse colour order, pruning when a vertex's class number (a bound
 * on a clique among it and the vertices before it) is below need. */
static int exists(Search *s, const word *adj, word *p, int need, int level)
{
    int W = s->W;
    if (need <= 0) return 1;
    if (need == 1) return lowest(p, W) >= 0;
    /* Features of one pose are never paired: a clique has one per pose at most. */
    if (!spans(s, p, need)) return 0;
    if (!node(s)) return 0;
    int m = colour_order(s, adj, p, level);
    const int *ov = s->ord_v + (size_t)level * s->n, *oc = s->ord_c + (size_t)level * s->n;
    word *q = s->scratch + (size_t)(level + 1) * W;
    for (int i = m - 1; i >= 0; i--) {
        if (oc[i] < need) return 0;
        int v = ov[i];
        const word *av = adj + (size_t)v * W;
        for (int t = 0; t < W; t++) q[t] = p[t] & av[t];
        if (exists(s, adj, q, need - 1, level + 1)) return 1;
        if (s->overflow) return 0;
        p[v >> 6] &= ~((word)1 << (v & 63));
    }
    return 0;
}

/* The size of the largest clique of adj in p (level `level`, destroyed) when it is at
 * most `upper` (cliques._clique_number): the branch and bound of Tomita and
 * Seki's MCQ on the colour order, stopping once a clique of `upper` or more vertices is
 * found (its size, then, is the result). */
static void expand(Search *s, const word *adj, word *p, int size, int level, int *best, int upper)
{
    int W = s->W;
    if (!node(s)) return;
    int m = colour_order(s, adj, p, level);
    const int *ov = s->ord_v + (size_t)level * s->n, *oc = s->ord_c + (size_t)level * s->n;
    word *q = s->scratch + (size_t)(level + 1) * W;
    for (int i = m - 1; i >= 0; i--) {
        if (size + oc[i] <= *best) return;
        int v = ov[i];
        const word *av = adj + (size_t)v * W;
        word any = 0;
        for (int t = 0; t < W; t++) {
            q[t] = p[t] & av[t];
            any |= q[t];
        }
        if (any) {
            expand(s, adj, q, size + 1, level + 1, best, upper);
            if (s->overflow) return;
        } else if (size + 1 > *best) {
            *best = size + 1;
        }
        if (*best >= upper) return;
        p[v >> 6] &= ~((word)1 << (v & 63));
    }
}

ASSOC_INTERNAL int clique_number(Search *s, const word *adj, const word *p, int upper)
{
    int best = 0;
    word *t = s->scratch;
    memcpy(t, p, sizeof(word) * (size_t)s->W);
    if (lowest(t, s->W) >= 0 && upper > 0) expand(s, adj, t, 0, 0, &best, upper);
    return best;
}

/* The lexicographically first need-clique of adj inside p, if greed finds it
 * (cliques._greedy_first): the vertices of p in increasing order, each adjacent to
 * all taken so far; if that reaches need members they are the lexicographically first
 * need-clique.  Appends them to out and returns 1, else 0 (out untouched).  p is
 * not modified; uses the set g (W words). */
static int greedy_first(const Search *s, const word *adj, const word *p, int need, word *g, int *out, int *len)
{
    int W = s->W, got = 0, gw = 0;
    memcpy(g, p, sizeof(word) * (size_t)W);
    for (;;) {
        while (gw < W && !g[gw]) gw++;
        if (gw == W) return 0;
        int v = gw * 64 + ctz64(g[gw]);
        out[*len + got++] = v;
        if (got == need) {
            *len += got;
            return 1;
        }
        const word *av = adj + (size_t)v * W;
        g[gw] &= av[gw] & ~(((word)2 << (v & 63)) - 1);
        for (int i = gw + 1; i < W; i++) g[i] &= av[i];
    }
}

/* The lexicographically first need-clique (need >= 1) of adj inside p (level L,
 * destroyed; cliques._lex_first), its members appended to out in increasing
 * order; 1 if found, 0 if there is none or the budget ran out.  Each member is the
 * lowest vertex that still has a completion among the higher common neighbours:
 * found by greed where it can be, else decided by exists(). */
static int lex_first(Search *s, const word *adj, word *p, int need, int L, int *out, int *len)
{
    int W = s->W;
    word *q = s->scratch + (size_t)(L + 1) * W, *t = s->scratch + (size_t)(L + 2) * W;
    /* exists() would refuse p at once, before counting a node (and greed cannot
     * succeed): the usual failure, and the cheapest test, so first. */
    if (!spans(s, p, need)) return 0;
    if (greedy_first(s, adj, p, need, t, out, len)) return 1;
    memcpy(t, p, sizeof(word) * (size_t)W);
    if (!exists(s, adj, t, need, L + 2)) return 0;
    while (need > 1) {
        int found = 0;
        for (int wi = 0; wi < W && !found; wi++) {
            word bits = p[wi];
            while (bits) {
                int v = wi * 64 + ctz64(bits);
                bits &= bits - 1;
                const word *av = adj + (size_t)v * W;
                /* q = the neighbours of v in p above v */
                for (int i = 0; i < wi; i++) q[i] = 0;
                q[wi] = p[wi] & av[wi] & ~(((word)2 << (v & 63)) - 1);
                for (int i = wi + 1; i < W; i++) q[i] = p[i] & av[i];
                out[*len] = v;
                (*len)++;
                if (greedy_first(s, adj, q, need - 1, t, out, len)) return 1;
                (*len)--;
                memcpy(t, q, sizeof(word) * (size_t)W);
                if (exists(s, adj, t, need - 1, L + 2)) {
                    out[(*len)++] = v;
                    memcpy(p, q, sizeof(word) * (size_t)W);
                    need--;
                    found = 1;
                    break;
                }
                if (s->overflow) return 0;
            }
        }
        if (!found) return 0; /* not reached: exists() found one */
    }
    out[(*len)++] = lowest(p, W);
    return 1;
}

/* Smallest k-clique of G_d among the round's vertices containing the pair a-b,
 * sorted into out (k ints); 1 if found. */
static inline int seed(Search *s, int a, int b, int k, int *out)
{
    int W = s->W, need = k - 2;
    if (!(test_bit(s->avail, a) && test_bit(s->avail, b))) return 0;
    word *p = s->scratch;
    const word *aa = s->adj + (size_t)a * W, *ab = s->adj + (size_t)b * W;
    int cnt = 0;
    for (int i = 0; i < W; i++) {
        p[i] = aa[i] & ab[i] & s->avail[i];
        cnt += popc64(p[i]);
    }
    if (cnt < need) return 0;
    int len = 0;
    if (!lex_first(s, s->adj, p, need, 0, out, &len)) return 0;
    out[len++] = a;
    out[len++] = b;
    /* k is small: insertion sort */
    for (int i = 1; i < k; i++) {
        int x = out[i], j = i - 1;
        while (j >= 0 && out[j] > x) {
            out[j + 1] = out[j];
            j--;
        }
        out[j + 1] = x;
    }
    return 1;
}

/* The largest subset of p (in place) in which every vertex has >= need neighbours of
 * adj (cliques._peel). */
ASSOC_INTERNAL void peel(const Search *s, const word *adj, word *p, int need)
{
    int W = s->W, changed = 1;
    while (changed) {
        changed = 0;
        for (int wi = 0; wi < W; wi++) {
            word bits = p[wi];
            while (bits) {
                int v = wi * 64 + ctz64(bits);
                bits &= bits - 1;
                const word *av = adj + (size_t)v * W;
                int deg = 0;
                for (int i = 0; i < W && deg < need; i++) deg += popc64(av[i] & p[i]);
                if (deg < need) {
                    p[wi] &= ~((word)1 << (v & 63));
                    changed = 1;
                }
            }
        }
    }
}

static int cmp_members(const int *x, const int *y, int k)
{
    for (int i = 0; i < k; i++)
        if (x[i] != y[i]) return x[i] < y[i] ? -1 : 1;
    return 0;
}

/* One round k over the pairs [0, e): accept k-cliques tightest first.  Appends each
 * accepted clique's diameter to diam_out (if not NULL) and its members to mem_out (if
 * not NULL); returns the number accepted, or -1 on budget overflow. */
ASSOC_INTERNAL long long round_k(Search *s, const Pair *pr, Py_ssize_t e, int k, int *fmem, char *fvalid,
                         double *diam_out, int *mem_out)
{
    int W = s->W;
    memset(s->adj, 0, sizeof(word) * (size_t)s->n * W);
    long long acc = 0;
    Py_ssize_t i = 0;
    while (i < e) {
        double d = pr[i].d;
        if (i + 1 == e || pr[i + 1].d != d) {
            /* The common case, a distance of one pair: its candidate, if any, is the
             * only one at this distance and is accepted (the loop below, unrolled). */
            int a = pr[i].a, b = pr[i].b;
            i++;
            if (!(test_bit(s->avail, a) && test_bit(s->avail, b))) continue;
            s->adj[(size_t)a * W + (b >> 6)] |= (word)1 << (b & 63);
            s->adj[(size_t)b * W + (a >> 6)] |= (word)1 << (a & 63);
            if (!seed(s, a, b, k, fmem)) {
                if (s->overflow) return -1;
                continue;
            }
            for (int x = 0; x < k; x++) s->avail[fmem[x] >> 6] &= ~((word)1 << (fmem[x] & 63));
            if (diam_out) diam_out[acc] = d;
            if (mem_out) memcpy(mem_out + acc * k, fmem, sizeof(int) * k);
            acc++;
            continue;
        }
        Py_ssize_t j = i;
        while (j < e && pr[j].d == d) {
            /* A pair with a vertex outside the round's set can be left out: the search
             * never reads such a vertex's adjacency nor keeps one in a candidate set,
             * and vertices only leave the set within a round. */
            int a = pr[j].a, b = pr[j].b;
            if (test_bit(s->avail, a) && test_bit(s->avail, b)) {
                s->adj[(size_t)a * W + (b >> 6)] |= (word)1 << (b & 63);
                s->adj[(size_t)b * W + (a >> 6)] |= (word)1 << (a & 63);
            }
            j++;
        }
        Py_ssize_t g = j - i, n_found = 0;
        for (Py_ssize_t t = 0; t < g; t++) {
            fvalid[t] = (char)seed(s, pr[i + t].a, pr[i + t].b, k, fmem + t * k);
            if (s->overflow) return -1;
            n_found += fvalid[t];
        }
        while (n_found) {
            Py_ssize_t best = -1;
            for (Py_ssize_t t = 0; t < g; t++)
                if (fvalid[t] && (best < 0 || cmp_members(fmem + t * k, fmem + best * k, k) < 0)) best = t;
            fvalid[best] = 0;
            n_found--;
            const int *m = fmem + best * k;
            for (int x = 0; x < k; x++) s->avail[m[x] >> 6] &= ~((word)1 << (m[x] & 63));
            if (diam_out) diam_out[acc] = d;
            if (mem_out) memcpy(mem_out + acc * k, m, sizeof(int) * k);
            acc++;
            /* Candidates sharing a vertex are gone; search their pairs again. */
            for (Py_ssize_t t = 0; t < g; t++) {
                if (!fvalid[t]) continue;
                const int *c = fmem + t * k;
                int hit = 0;
                for (int x = 0; x < k && !hit; x++) hit = !test_bit(s->avail, c[x]);
                if (!hit) continue;
                fvalid[t] = (char)seed(s, pr[i + t].a, pr[i + t].b, k, fmem + t * k);
                if (s->overflow) return -1;
                if (!fvalid[t]) n_found--;
            }
        }
        i = j;
    }
    return acc;
}

