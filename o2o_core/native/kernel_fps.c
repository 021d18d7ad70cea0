/*
 * Farthest point sampling (FPS) of one or more clouds, with exactly the rule of the torch
 * reference (o2o_core.ops.fps._fps_torch):
 *
 *   min_d = +inf;  cur = start
 *   repeat take times:  emit cur;
 *       min_d[j] = min(min_d[j], dx*dx + dy*dy + dz*dz)   (float32, dx = p_j - c, no FMA)
 *       min_d[cur] = -1                                   (a chosen point never wins again)
 *       cur = argmax_j min_d[j], ties to the lowest index
 *
 * Build with -ffp-contract=off (o2o_core/native/__init__.py) so the compiler keeps the
 * separate multiplies and adds of the torch path; the results are then bit-identical.
 *
 * Speed comes from two things:
 *
 * 1. Structure of arrays in blocks of BLOCK points.  The update loop runs over LANES
 *    lanes with if-converted selects, which gcc -O3 -march=native vectorises (one AVX-512
 *    register per 16 points), and fuses the block's argmax into it: per lane the largest
 *    min_d and, among equal ones, the lowest original index; the 16 lanes are then reduced
 *    without branches (vector max of an order-preserving integer key, vector min of the
 *    indices that hold it).
 * 2. Exact pruning.  The points are ordered along a Morton curve (10 bits per axis, stable
 *    radix sort) and cut into blocks; the blocks are the leaves of a complete binary tree
 *    whose nodes hold their points' bounding box and the (max min_d, lowest index) of
 *    their points.  A node is skipped when lb >= max, where lb is gx*gx + gy*gy + gz*gz
 *    of the per-axis gaps from the new centre c to the box, in the same float operations
 *    as the distances.  Round-to-nearest is monotonic, so for every point p of the box
 *    |fl(p_x - c_x)| >= gx (and so on), hence its computed distance is >= lb >= max >=
 *    its min_d: its running minimum would not change, and skipping it is exact, not an
 *    approximation.  Late in a run a new centre touches only the few blocks near it, so
 *    the cost per sample falls from O(n) towards O(log n + points near the centre).
 *    prune = 0 visits every block (the plain sweep; same result).
 *
 * Non-finite coordinates break the ordering argument (NaN compares false); such a cloud
 * is refused (return -3) and the caller uses the torch path.
 */

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define LANES 16
#define BLOCK 128    /* points per leaf, a multiple of LANES (32-256 measured; 128-256 best) */

typedef struct {
    int64_t leaves;                 /* P: a power of two >= number of blocks */
    int levels;                     /* log2(P) */
    float *x, *y, *z, *d;           /* [blocks * BLOCK], Morton order */
    int32_t *id;                    /* original index of each slot (INT32_MAX: padding) */
    float *lo, *hi;                 /* [2P][3] node boxes */
    float *nmax;                    /* [2P] largest min_d under the node */
    int32_t *narg;                  /* [2P] its lowest original index */
    int prune;
} fps_tree;

static uint32_t spread10(uint32_t v) {
    v &= 0x3ffu;
    v = (v | (v << 16)) & 0x030000ffu;
    v = (v | (v << 8)) & 0x0300f00fu;
    v = (v | (v << 4)) & 0x030c30c3u;
    v = (v | (v << 2)) & 0x09249249u;
    return v;
}

/* Stable LSD radix sort of (key, idx) by the low 30 bits of key, three 10-bit passes. */
static void radix_sort(uint32_t *key, int32_t *idx, uint32_t *tkey, int32_t *tidx, int64_t n) {
    int64_t count[1025];
    for (int shift = 0; shift < 30; shift += 10) {
        memset(count, 0, sizeof(count));
        for (int64_t i = 0; i < n; ++i) count[((key[i] >> shift) & 0x3ffu) + 1]++;
        for (int b = 0; b < 1024; ++b) count[b + 1] += count[b];
        for (int64_t i = 0; i < n; ++i) {
            int64_t at = count[(key[i] >> shift) & 0x3ffu]++;
            tkey[at] = key[i];
            tidx[at] = idx[i];
        }
        memcpy(key, tkey, sizeof(uint32_t) * n);
        memcpy(idx, tidx, sizeof(int32_t) * n);
    }
}

/* (a, i) beats (b, j): larger distance, then lower index. */
static inline int wins(float a, int32_t i, float b, int32_t j) {
    return a > b || (a == b && i < j);
}

/* Distance from c to [lo, hi] along one axis: lo - c, c - hi or 0, exactly (at most one
 * term is positive), without branches. */
static inline float gap(float c, float lo, float hi) {
    float a = lo - c, b = c - hi;
    return (a > 0.0f ? a : 0.0f) + (b > 0.0f ? b : 0.0f);
}

/* Integer whose signed order is the float order (no NaN here); its own inverse. */
static inline int32_t order_key(float f) {
    int32_t b;
    memcpy(&b, &f, sizeof b);
    return b ^ ((b >> 31) & 0x7fffffff);
}

static inline float from_order_key(int32_t k) {
    int32_t b = k ^ ((k >> 31) & 0x7fffffff);
    float f;
    memcpy(&f, &b, sizeof f);
    return f;
}

/* Update one block's running minima for centre c; returns its (max, argmax) in *mx, *arg. */
static void update_block(float *restrict x, float *restrict y, float *restrict z, float *restrict d,
                         const int32_t *restrict id, float cx, float cy, float cz, float *mx, int32_t *arg) {
    float lm[LANES];
    int32_t li[LANES];
    for (int l = 0; l < LANES; ++l) { lm[l] = -INFINITY; li[l] = INT32_MAX; }
    for (int j = 0; j < BLOCK; j += LANES) {
        for (int l = 0; l < LANES; ++l) {
            float dx = x[j + l] - cx, dy = y[j + l] - cy, dz = z[j + l] - cz;
            float e = dx * dx + dy * dy + dz * dz;
            float old = d[j + l];
            float m = e < old ? e : old;
            d[j + l] = m;
            int32_t k = id[j + l];
            int better = (m > lm[l]) | ((m == lm[l]) & (k < li[l]));
            lm[l] = better ? m : lm[l];
            li[l] = better ? k : li[l];
        }
    }
    /* Lane reduction without branches: max as an order-preserving integer key, then the
     * lowest index among the lanes that hold it (both loops are vector reductions). */
    int32_t key[LANES], kbest = INT32_MIN, ibest = INT32_MAX;
    for (int l = 0; l < LANES; ++l) key[l] = order_key(lm[l]);
    for (int l = 0; l < LANES; ++l) kbest = key[l] > kbest ? key[l] : kbest;
    for (int l = 0; l < LANES; ++l) {
        int32_t c = key[l] == kbest ? li[l] : INT32_MAX;
        ibest = c < ibest ? c : ibest;
    }
    *mx = from_order_key(kbest);
    *arg = ibest;
}

static void combine(fps_tree *t, int64_t node) {
    int64_t a = 2 * node, b = a + 1;
    int ab = wins(t->nmax[b], t->narg[b], t->nmax[a], t->narg[a]);
    t->nmax[node] = ab ? t->nmax[b] : t->nmax[a];
    t->narg[node] = ab ? t->narg[b] : t->narg[a];
}

/* Visit node (at tree level `level`, root 0) for centre c; `path` is the leaf holding c. */
static void visit(fps_tree *t, int64_t node, int level, int64_t path, float cx, float cy, float cz) {
    if (t->nmax[node] == -INFINITY) return;   /* only padding leaves below */
    int on_path = (path >> (t->levels - level)) == node;
    if (!on_path && t->prune) {
        const float *lo = t->lo + 3 * node, *hi = t->hi + 3 * node;
        float gx = gap(cx, lo[0], hi[0]), gy = gap(cy, lo[1], hi[1]), gz = gap(cz, lo[2], hi[2]);
        float lb = gx * gx + gy * gy + gz * gz;
        if (lb >= t->nmax[node]) return;
    }
    if (level == t->levels) {
        int64_t s = (node - t->leaves) * BLOCK;
        update_block(t->x + s, t->y + s, t->z + s, t->d + s, t->id + s, cx, cy, cz, t->nmax + node, t->narg + node);
        return;
    }
    visit(t, 2 * node, level + 1, path, cx, cy, cz);
    visit(t, 2 * node + 1, level + 1, path, cx, cy, cz);
    combine(t, node);
}

static int fps_one(const float *xyz, int64_t n, int64_t take, int64_t start, int64_t *out, int prune) {
    if (n < 1 || n > INT32_MAX - BLOCK || take < 1 || take > n || start < 0 || start >= n) return -1;
    float lo3[3] = {INFINITY, INFINITY, INFINITY}, hi3[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int64_t i = 0; i < n; ++i)
        for (int a = 0; a < 3; ++a) {
            float v = xyz[3 * i + a];
            if (!isfinite(v)) return -3;
            if (v < lo3[a]) lo3[a] = v;
            if (v > hi3[a]) hi3[a] = v;
        }
    int64_t blocks = (n + BLOCK - 1) / BLOCK, leaves = 1;
    int levels = 0;
    while (leaves < blocks) { leaves *= 2; ++levels; }
    int64_t slots = blocks * BLOCK;
    fps_tree t = {.leaves = leaves, .levels = levels, .prune = prune};
    uint32_t *key = malloc(sizeof(uint32_t) * n), *tkey = malloc(sizeof(uint32_t) * n);
    int32_t *order = malloc(sizeof(int32_t) * n), *torder = malloc(sizeof(int32_t) * n);
    int32_t *pos = malloc(sizeof(int32_t) * n);
    t.x = malloc(sizeof(float) * slots); t.y = malloc(sizeof(float) * slots);
    t.z = malloc(sizeof(float) * slots); t.d = malloc(sizeof(float) * slots);
    t.id = malloc(sizeof(int32_t) * slots);
    t.lo = malloc(sizeof(float) * 6 * leaves); t.hi = malloc(sizeof(float) * 6 * leaves);
    t.nmax = malloc(sizeof(float) * 2 * leaves); t.narg = malloc(sizeof(int32_t) * 2 * leaves);
    int status = 0;
    if (!key || !tkey || !order || !torder || !pos || !t.x || !t.y || !t.z || !t.d || !t.id || !t.lo || !t.hi ||
        !t.nmax || !t.narg) { status = -2; goto done; }

    /* Morton order (10 bits per axis over the cloud's box). */
    for (int64_t i = 0; i < n; ++i) {
        uint32_t code = 0;
        for (int a = 0; a < 3; ++a) {
            double span = (double)hi3[a] - (double)lo3[a];
            double q = span > 0 ? ((double)xyz[3 * i + a] - lo3[a]) / span * 1023.0 : 0.0;
            uint32_t qi = q >= 1023.0 ? 1023u : (uint32_t)q;
            code |= spread10(qi) << a;
        }
        key[i] = code;
        order[i] = (int32_t)i;
    }
    radix_sort(key, order, tkey, torder, n);
    for (int64_t s = 0; s < slots; ++s) {
        int64_t src = order[s < n ? s : (blocks - 1) * BLOCK];   /* padding repeats a point of its block */
        t.x[s] = xyz[3 * src]; t.y[s] = xyz[3 * src + 1]; t.z[s] = xyz[3 * src + 2];
        t.d[s] = s < n ? INFINITY : -1.0f;
        t.id[s] = s < n ? order[s] : INT32_MAX;
        if (s < n) pos[order[s]] = (int32_t)s;
    }
    /* Leaf boxes, then the inner nodes'. */
    for (int64_t b = 0; b < leaves; ++b) {
        int64_t node = leaves + b;
        float *lo = t.lo + 3 * node, *hi = t.hi + 3 * node;
        if (b >= blocks) {
            lo[0] = lo[1] = lo[2] = hi[0] = hi[1] = hi[2] = 0.0f;
            t.nmax[node] = -INFINITY; t.narg[node] = INT32_MAX;
            continue;
        }
        lo[0] = hi[0] = t.x[b * BLOCK]; lo[1] = hi[1] = t.y[b * BLOCK]; lo[2] = hi[2] = t.z[b * BLOCK];
        int32_t first = INT32_MAX;      /* what update_block would report while every min_d is +inf */
        for (int64_t s = b * BLOCK; s < (b + 1) * BLOCK; ++s) {
            float p[3] = {t.x[s], t.y[s], t.z[s]};
            for (int a = 0; a < 3; ++a) {
                if (p[a] < lo[a]) lo[a] = p[a];
                if (p[a] > hi[a]) hi[a] = p[a];
            }
            if (t.id[s] < first) first = t.id[s];
        }
        t.nmax[node] = INFINITY; t.narg[node] = first;
    }
    for (int64_t node = leaves - 1; node >= 1; --node) {
        const float *la = t.lo + 6 * node, *ha = t.hi + 6 * node;     /* children 2node, 2node+1 */
        int ea = t.nmax[2 * node] == -INFINITY, eb = t.nmax[2 * node + 1] == -INFINITY;
        for (int a = 0; a < 3; ++a) {
            float l0 = la[a], l1 = la[3 + a], h0 = ha[a], h1 = ha[3 + a];
            t.lo[3 * node + a] = ea ? l1 : (eb ? l0 : (l0 < l1 ? l0 : l1));
            t.hi[3 * node + a] = ea ? h1 : (eb ? h0 : (h0 > h1 ? h0 : h1));
        }
        combine(&t, node);
    }

    int64_t cur = start;
    for (int64_t i = 0;; ++i) {
        out[i] = cur;
        if (i + 1 == take) break;
        int64_t s = pos[cur];
        t.d[s] = -1.0f;
        visit(&t, 1, 0, leaves + s / BLOCK, t.x[s], t.y[s], t.z[s]);
        cur = t.narg[1];
    }
done:
    free(key); free(tkey); free(order); free(torder); free(pos);
    free(t.x); free(t.y); free(t.z); free(t.d); free(t.id);
    free(t.lo); free(t.hi); free(t.nmax); free(t.narg);
    return status;
}

/*
 * FPS of `batch` clouds xyz [batch, n, 3] (float32, row-major), `take` samples each
 * (1 <= take <= n) from starts [batch] -> out [batch, take] int64 indices in FPS order.
 * prune = 0 updates every point at every step (the plain O(n * take) sweep; for tests
 * and measurements), 1 skips boxes that provably do not change (same result).
 * Returns 0, -1 (bad arguments), -2 (out of memory) or -3 (a non-finite coordinate; the
 * rows before that cloud are filled).
 */
int o2o_fps(const float *xyz, int64_t batch, int64_t n, int64_t take, const int64_t *starts, int64_t *out,
            int prune) {
    for (int64_t b = 0; b < batch; ++b) {
        int status = fps_one(xyz + 3 * n * b, n, take, starts[b], out + take * b, prune);
        if (status != 0) return status;
    }
    return 0;
}
