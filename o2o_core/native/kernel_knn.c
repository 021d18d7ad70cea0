/*
 * Exact t-nearest-neighbour search for the object-kernel convolution (paper eq. 1).
 *
 * The queries are the acting object's m kernel points moved to each of c seeds:
 * q = base[j] + seed[s] (float32, the same single rounding as the torch reference).
 * Every kernel point of a seed lies within a few centimetres of the others, so instead
 * of one tree search per query we search per *group* of nearby kernel points, with
 * candidate sets that are provably large enough:
 *
 *   d_t(x) = distance from x to its t-th nearest scene point.  For any two points x, y:
 *   d_t(x) <= d_t(y) + |x - y|   (the t nearest points of y are within that distance of x).
 *   So the t nearest points of x lie within d_t(y) + 2|x - y| of y.
 *
 * Per seed s (kernel centre k_s = seed + centre of all base points):
 *   1. d_t(k_s) by a sweep over the scene sorted along x;
 *   2. C_s = scene points within d_t(k_s) + max_g 2(|g - k_s| + r_g) of k_s, where g runs
 *      over the group centres and r_g is the radius of group g: it holds the t nearest
 *      points of every group centre and of every kernel point;
 *   3. per group g: d_t(g) exactly over C_s, then C_g = points of C_s within
 *      d_t(g) + 2 r_g of g: it holds the t nearest points of every kernel point of g;
 *   4. per kernel point of g: the t nearest among C_g.  With AVX-512 (and ``vector`` set)
 *      the group's kernel points run 16 at a time, one per vector lane: every candidate of
 *      C_g is compared with all 16 at once and inserted into 16 sorted top-t lists held in
 *      registers (branch-free blends), instead of one scalar search per kernel point.
 * All radii get a small relative and absolute margin against float rounding; the final
 * squared distances use the reference's expression, so results are exact.
 *
 * Squared distances use dx*dx + dy*dy + dz*dz with dx = q - p, the very expression of
 * o2o_core.inference.three_nn.squared_distances; build with -ffp-contract=off so the
 * compiler does not fuse them into FMAs (different rounding).  Ties are broken by the
 * lower scene index, so the result equals a stable brute force.
 */

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__AVX2__) || defined(__AVX512F__)
#include <immintrin.h>
#endif

#define O2O_T_MAX 8
#define REL_MARGIN 1e-4f
#define ABS_MARGIN 1e-6f

typedef struct {
    float d2[O2O_T_MAX];
    int32_t idx[O2O_T_MAX];
    int t;
} topt;

static inline void topt_init(topt *k, int t) {
    k->t = t;
    for (int i = 0; i < t; ++i) { k->d2[i] = INFINITY; k->idx[i] = INT32_MAX; }
}

/* (d2, i) precedes (e2, j): smaller distance, then lower index. */
static inline int before(float d2, int32_t i, float e2, int32_t j) {
    return d2 < e2 || (d2 == e2 && i < j);
}

static inline float sqdist(float qx, float qy, float qz, float px, float py, float pz) {
    float dx = qx - px, dy = qy - py, dz = qz - pz;
    return dx * dx + dy * dy + dz * dz;
}

static inline float grow(float r) { return r * (1.0f + REL_MARGIN) + ABS_MARGIN; }

static inline void topt_push(topt *k, float d2, int32_t i) {
    int pos = k->t - 1;
    if (!before(d2, i, k->d2[pos], k->idx[pos])) return;
    while (pos > 0 && before(d2, i, k->d2[pos - 1], k->idx[pos - 1])) {
        k->d2[pos] = k->d2[pos - 1];
        k->idx[pos] = k->idx[pos - 1];
        --pos;
    }
    k->d2[pos] = d2;
    k->idx[pos] = i;
}

/* Squared distances from q to n points (SoA) into out[n]; a plain loop the compiler vectorises. */
static void distances(float qx, float qy, float qz, const float *restrict x, const float *restrict y,
                      const float *restrict z, int64_t n, float *restrict out) {
    for (int64_t p = 0; p < n; ++p) {
        float dx = qx - x[p], dy = qy - y[p], dz = qz - z[p];
        out[p] = dx * dx + dy * dy + dz * dz;
    }
}

/* Push every (d2[p], idx[p]) with d2[p] <= bound into k.  ``bound`` is an upper bound of
 * the t-th smallest d2 (from t known points, or INFINITY), so nothing that belongs in k is
 * skipped; most entries are beyond it and whole blocks go with one vector compare. */
static void push_all(topt *k, const float *d2, const int32_t *idx, int64_t n, float bound) {
    int64_t p = 0;
#if defined(__AVX512F__)
    for (; p + 16 <= n; p += 16) {
        __m512 v = _mm512_loadu_ps(d2 + p);
        __mmask16 hit = _mm512_cmp_ps_mask(v, _mm512_set1_ps(fminf(bound, k->d2[k->t - 1])), _CMP_LE_OQ);
        while (hit) {
            int lane = __builtin_ctz(hit);
            if (d2[p + lane] <= bound) topt_push(k, d2[p + lane], idx[p + lane]);
            hit &= hit - 1;
        }
    }
#elif defined(__AVX2__)
    for (; p + 8 <= n; p += 8) {
        __m256 v = _mm256_loadu_ps(d2 + p);
        int hit = _mm256_movemask_ps(_mm256_cmp_ps(v, _mm256_set1_ps(fminf(bound, k->d2[k->t - 1])), _CMP_LE_OQ));
        while (hit) {
            int lane = __builtin_ctz(hit);
            if (d2[p + lane] <= bound) topt_push(k, d2[p + lane], idx[p + lane]);
            hit &= hit - 1;
        }
    }
#endif
    for (; p < n; ++p)
        if (d2[p] <= bound) topt_push(k, d2[p], idx[p]);
}

/* Upper bound of the t-th smallest squared distance from q: the largest squared distance
 * from q to the t points of ``known`` (any t distinct scene points; xyz [n, 3]). */
static float known_bound(const topt *known, const float *xyz, float qx, float qy, float qz) {
    float b = 0.0f;
    for (int l = 0; l < known->t; ++l) {
        const float *p = xyz + 3 * (int64_t)known->idx[l];
        float d2 = sqdist(qx, qy, qz, p[0], p[1], p[2]);
        if (d2 > b) b = d2;
    }
    return grow(sqrtf(b)) * grow(sqrtf(b));
}


/* First position in xs[0..n) with xs[pos] >= v (xs ascending). */
static int64_t lower_bound(const float *xs, int64_t n, float v) {
    int64_t lo = 0, hi = n;
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (xs[mid] < v) lo = mid + 1; else hi = mid;
    }
    return lo;
}

/*
 * Scene sorted along x: sx/sy/sz [n] coordinates in that order, sidx [n] original
 * indices.  d_t of point (qx, qy, qz) by sweeping outwards from its x position and
 * stopping once the x gap alone exceeds the current t-th distance.
 */
static float sweep_dt(const float *sx, const float *sy, const float *sz, const int32_t *sidx,
                      int64_t n, int t, float qx, float qy, float qz, topt *out) {
    topt k;
    topt_init(&k, t);
    int64_t right = lower_bound(sx, n, qx), left = right - 1;
    while (left >= 0 || right < n) {
        float gl = left >= 0 ? qx - sx[left] : INFINITY;
        float gr = right < n ? sx[right] - qx : INFINITY;
        int64_t p;
        float gap;
        if (gl <= gr) { p = left--; gap = gl; } else { p = right++; gap = gr; }
        if (gap * gap > k.d2[t - 1]) break;
        topt_push(&k, sqdist(qx, qy, qz, sx[p], sy[p], sz[p]), sidx[p]);
    }
    *out = k;
    return sqrtf(k.d2[t - 1]);
}

/* The t nearest of q among n candidates (SoA x, y, z, idx), warm-started by the t points
 * of ``prev``; d2buf [n] receives the squared distances (reused by the caller). */
static void nearest(topt *out, const topt *prev, const float *xyz, float qx, float qy, float qz,
                    const float *x, const float *y, const float *z, const int32_t *idx, int64_t n,
                    float *d2buf) {
    topt_init(out, prev->t);
    distances(qx, qy, qz, x, y, z, n, d2buf);
    push_all(out, d2buf, idx, n, known_bound(prev, xyz, qx, qy, qz));
}

/* Copy the entries p with d2[p] <= r2 (in order) from (x, y, z, idx) to the out arrays;
 * returns their count.  AVX-512 compress stores where available. */
static int64_t select_within(const float *d2, const float *x, const float *y, const float *z,
                             const int32_t *idx, int64_t n, float r2, float *ox, float *oy, float *oz,
                             int32_t *oidx) {
    int64_t p = 0, k = 0;
#if defined(__AVX512F__)
    const __m512 lim = _mm512_set1_ps(r2);
    for (; p + 16 <= n; p += 16) {
        __mmask16 in = _mm512_cmp_ps_mask(_mm512_loadu_ps(d2 + p), lim, _CMP_LE_OQ);
        if (!in) continue;
        _mm512_mask_compressstoreu_ps(ox + k, in, _mm512_loadu_ps(x + p));
        _mm512_mask_compressstoreu_ps(oy + k, in, _mm512_loadu_ps(y + p));
        _mm512_mask_compressstoreu_ps(oz + k, in, _mm512_loadu_ps(z + p));
        _mm512_mask_compressstoreu_epi32(oidx + k, in, _mm512_loadu_si512(idx + p));
        k += __builtin_popcount(in);
    }
#endif
    for (; p < n; ++p) {
        if (d2[p] <= r2) { ox[k] = x[p]; oy[k] = y[p]; oz[k] = z[p]; oidx[k] = idx[p]; ++k; }
    }
    return k;
}


#if defined(__AVX512F__)
/* Lanes where (d, i) precedes (D, I): smaller distance, then lower index (see before()). */
static inline __mmask16 before16(__m512 d, __m512i i, __m512 D, __m512i I) {
    __mmask16 lt = _mm512_cmp_ps_mask(d, D, _CMP_LT_OQ);
    __mmask16 eq = _mm512_cmp_ps_mask(d, D, _CMP_EQ_OQ);
    return lt | (eq & _mm512_cmplt_epi32_mask(i, I));
}

/* Squared distances from the 16 lane queries to one candidate: the scalar expression. */
static inline __m512 dist16(__m512 qx, __m512 qy, __m512 qz, float px, float py, float pz) {
    __m512 dx = _mm512_sub_ps(qx, _mm512_set1_ps(px));
    __m512 dy = _mm512_sub_ps(qy, _mm512_set1_ps(py));
    __m512 dz = _mm512_sub_ps(qz, _mm512_set1_ps(pz));
    return _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)), _mm512_mul_ps(dz, dz));
}

/* Insert (d, id) into each lane's sorted top-t list (D, I) where it belongs (branch-free:
 * a mispredicted early exit costs more than the blends). */
static inline __attribute__((always_inline)) void insert16(__m512 *D, __m512i *I, int t, __m512 d, __m512i id) {
    __mmask16 below = before16(d, id, D[t - 1], I[t - 1]);
    for (int l = t - 1; l >= 1; --l) {             /* shift down where (d, id) goes above l */
        __mmask16 above = before16(d, id, D[l - 1], I[l - 1]);
        D[l] = _mm512_mask_mov_ps(_mm512_mask_mov_ps(D[l], below, d), above, D[l - 1]);
        I[l] = _mm512_mask_mov_epi32(_mm512_mask_mov_epi32(I[l], below, id), above, I[l - 1]);
        below = above;
    }
    D[0] = _mm512_mask_mov_ps(D[0], below, d);
    I[0] = _mm512_mask_mov_epi32(I[0], below, id);
}

/*
 * Stage 4 for up to 16 kernel points at once: lane l is kernel point j0 + l (cnt <= 16 of
 * them), query q_l = base[j0 + l] + (ox, oy, oz).  Every candidate (gx, gy, gz, gi)[p] is
 * measured against all lanes with the scalar path's expression and rounding, then
 * inserted into each lane's sorted top-t list (D, I: [t] vectors) where it belongs.
 * The result is the same (d2, index) order as the scalar search.  Always inlined, so a
 * constant ``t`` unrolls the insertion and keeps the lists in registers.
 */
static inline __attribute__((always_inline)) void
nearest16(const float *base, int64_t j0, int64_t cnt, float ox, float oy, float oz, const float *gx,
          const float *gy, const float *gz, const int32_t *gi, int64_t ng, int t, int64_t *out_idx,
          float *out_d2) {
    float qx[16], qy[16], qz[16];
    for (int l = 0; l < 16; ++l) {
        const float *b = base + 3 * (j0 + (l < cnt ? l : 0));     /* idle lanes repeat lane 0 */
        qx[l] = b[0] + ox; qy[l] = b[1] + oy; qz[l] = b[2] + oz;
    }
    const __m512 QX = _mm512_loadu_ps(qx), QY = _mm512_loadu_ps(qy), QZ = _mm512_loadu_ps(qz);
    __m512 D[O2O_T_MAX];
    __m512i I[O2O_T_MAX];
    for (int l = 0; l < t; ++l) { D[l] = _mm512_set1_ps(INFINITY); I[l] = _mm512_set1_epi32(INT32_MAX); }
    for (int64_t p = 0; p < ng; ++p)
        insert16(D, I, t, dist16(QX, QY, QZ, gx[p], gy[p], gz[p]), _mm512_set1_epi32(gi[p]));
    float dd[O2O_T_MAX][16];
    int32_t ii[O2O_T_MAX][16];
    for (int l = 0; l < t; ++l) { _mm512_storeu_ps(dd[l], D[l]); _mm512_storeu_si512(ii[l], I[l]); }
    for (int64_t q = 0; q < cnt; ++q)
        for (int l = 0; l < t; ++l) { out_idx[q * t + l] = ii[l][q]; out_d2[q * t + l] = dd[l][q]; }
}

/* Stage 4 for kernel points j0 .. j1 - 1 of one group, 16 lanes at a time. */
static void nearest_group16(const float *base, int64_t j0, int64_t j1, float ox, float oy, float oz,
                            const float *gx, const float *gy, const float *gz, const int32_t *gi, int64_t ng,
                            int t, int64_t *out_idx, float *out_d2) {
    for (int64_t j = j0; j < j1; j += 16) {
        int64_t cnt = j1 - j < 16 ? j1 - j : 16;
        int64_t *oi = out_idx + (j - j0) * t;
        float *od = out_d2 + (j - j0) * t;
        if (t == 3) nearest16(base, j, cnt, ox, oy, oz, gx, gy, gz, gi, ng, 3, oi, od);
        else nearest16(base, j, cnt, ox, oy, oz, gx, gy, gz, gi, ng, t, oi, od);
    }
}
#endif

/*
 * o2o_kernel_knn: exact t-NN of the kernel points of c seeds.
 *
 *   xyz: [n, 3] the scene; sx, sy, sz, sidx: [n] the same sorted by x (see sweep_dt); n >= t.
 *   base: [m, 3] kernel points relative to the seed, grouped: group g is rows
 *         gstart[g] .. gstart[g + 1] - 1 (gstart [G + 1], gstart[0] = 0, gstart[G] = m).
 *   seeds: [c, 3].
 *   out_idx: [c * m, t] int64 scene indices, row s * m + j, nearest first.
 *   out_d2: [c * m, t] float32 squared distances (the caller takes the square root, with the
 *           same sqrt as the reference: torch's vectorised sqrt is not always sqrtf's).
 *
 *   out_w: NULL, or [c * m, t] float32 receiving the eq.-1 weights of each row:
 *          r_l = 1 / (sqrt(d2_l) + 1e-8), w_l = r_l / sum_l r_l (o2o_core.inference.three_nn.
 *          idw_from_distances in float32), so the caller skips a pass of torch ops.
 *   vector: nonzero runs stage 4 on 16 kernel points at once where the library was built
 *           with AVX-512 (see o2o_kernel_knn_vector_lanes); 0 forces the scalar search.
 *           Both give the same result.
 *
 * Returns 0, or -1 on bad arguments, -2 when out of memory.
 */
int o2o_kernel_knn(const float *xyz, const float *sx, const float *sy, const float *sz, const int32_t *sidx, int64_t n,
                   const float *base, int64_t m, const int64_t *gstart, int64_t G,
                   const float *seeds, int64_t c, int t, int64_t *out_idx, float *out_d2, int vector,
                   float *out_w) {
    (void)vector;                 /* unused without AVX-512 */
    if (t < 1 || t > O2O_T_MAX || n < t || m < 1 || G < 1 || gstart[0] != 0 || gstart[G] != m) return -1;
    float *gc = malloc(sizeof(float) * 3 * G), *gr = malloc(sizeof(float) * G);
    float *cx = malloc(sizeof(float) * n), *cy = malloc(sizeof(float) * n), *cz = malloc(sizeof(float) * n);
    float *cd = malloc(sizeof(float) * n);
    int32_t *ci = malloc(sizeof(int32_t) * n);
    float *gx = malloc(sizeof(float) * n), *gy = malloc(sizeof(float) * n), *gz = malloc(sizeof(float) * n);
    int32_t *gi = malloc(sizeof(int32_t) * n);
    float *gd = malloc(sizeof(float) * n);
    int status = 0;
    if (!gc || !gr || !cx || !cy || !cz || !cd || !ci || !gx || !gy || !gz || !gi || !gd) { status = -2; goto done; }

    /* Group centres (relative to the seed), radii, and the centre of all kernel points. */
    double ax = 0, ay = 0, az = 0;
    for (int64_t j = 0; j < m; ++j) { ax += base[3 * j]; ay += base[3 * j + 1]; az += base[3 * j + 2]; }
    const float kx = (float)(ax / m), ky = (float)(ay / m), kz = (float)(az / m);
    float extra = 0.0f;     /* max_g 2 (|g - k| + r_g) */
    for (int64_t g = 0; g < G; ++g) {
        int64_t a = gstart[g], b = gstart[g + 1];
        if (b <= a) { status = -1; goto done; }
        double mx = 0, my = 0, mz = 0;
        for (int64_t j = a; j < b; ++j) { mx += base[3 * j]; my += base[3 * j + 1]; mz += base[3 * j + 2]; }
        gc[3 * g] = (float)(mx / (b - a)); gc[3 * g + 1] = (float)(my / (b - a)); gc[3 * g + 2] = (float)(mz / (b - a));
        float r2 = 0.0f;
        for (int64_t j = a; j < b; ++j) {
            float d2 = sqdist(base[3 * j], base[3 * j + 1], base[3 * j + 2], gc[3 * g], gc[3 * g + 1], gc[3 * g + 2]);
            if (d2 > r2) r2 = d2;
        }
        gr[g] = grow(sqrtf(r2));
        float dg = grow(sqrtf(sqdist(gc[3 * g], gc[3 * g + 1], gc[3 * g + 2], kx, ky, kz)));
        if (2.0f * (dg + gr[g]) > extra) extra = 2.0f * (dg + gr[g]);
    }

    for (int64_t s = 0; s < c; ++s) {
        const float ox = seeds[3 * s], oy = seeds[3 * s + 1], oz = seeds[3 * s + 2];
        const float ks_x = kx + ox, ks_y = ky + oy, ks_z = kz + oz;
        /* 1-2: candidates of the whole seed. */
        topt prev;     /* the t nearest points of the last point searched: a warm start */
        float rs = grow(sweep_dt(sx, sy, sz, sidx, n, t, ks_x, ks_y, ks_z, &prev) + extra);
        float rs2 = rs * rs;
        /* the x slab |x - ks_x| <= rs of the sorted scene, then the ball inside it */
        int64_t lo = lower_bound(sx, n, ks_x - rs), hi = lo;
        while (hi < n && sx[hi] <= ks_x + rs) ++hi;
        distances(ks_x, ks_y, ks_z, sx + lo, sy + lo, sz + lo, hi - lo, cd);
        int64_t nc = select_within(cd, sx + lo, sy + lo, sz + lo, sidx + lo, hi - lo, rs2, cx, cy, cz, ci);
        for (int64_t g = 0; g < G; ++g) {
            /* 3: d_t of the group centre over C_s, then the group's own candidates. */
            const float qx = gc[3 * g] + ox, qy = gc[3 * g + 1] + oy, qz = gc[3 * g + 2] + oz;
            topt kg;
            nearest(&kg, &prev, xyz, qx, qy, qz, cx, cy, cz, ci, nc, cd);
            prev = kg;
            float rg = grow(sqrtf(kg.d2[t - 1]) + 2.0f * gr[g]);
            float rg2 = rg * rg;
            int64_t ng = select_within(cd, cx, cy, cz, ci, nc, rg2, gx, gy, gz, gi);
            /* 4: every kernel point of the group. */
#if defined(__AVX512F__)
            if (vector) {
                int64_t row = (s * m + gstart[g]) * t;
                nearest_group16(base, gstart[g], gstart[g + 1], ox, oy, oz, gx, gy, gz, gi, ng, t,
                                out_idx + row, out_d2 + row);
                continue;
            }
#endif
            for (int64_t j = gstart[g]; j < gstart[g + 1]; ++j) {
                const float px = base[3 * j] + ox, py = base[3 * j + 1] + oy, pz = base[3 * j + 2] + oz;
                topt kq;
                nearest(&kq, &prev, xyz, px, py, pz, gx, gy, gz, gi, ng, gd);
                prev = kq;
                int64_t row = (s * m + j) * t;
                for (int l = 0; l < t; ++l) { out_idx[row + l] = kq.idx[l]; out_d2[row + l] = kq.d2[l]; }
            }
        }
    }
    if (out_w) {
        for (int64_t r = 0; r < c * m; ++r) {
            float rec[O2O_T_MAX], sum = 0.0f;
            for (int l = 0; l < t; ++l) { rec[l] = 1.0f / (sqrtf(out_d2[r * t + l]) + 1e-8f); sum += rec[l]; }
            for (int l = 0; l < t; ++l) out_w[r * t + l] = rec[l] / sum;
        }
    }
done:
    free(gc); free(gr); free(cx); free(cy); free(cz); free(cd); free(ci); free(gx); free(gy); free(gz); free(gi); free(gd);
    return status;
}

/* Kernel points per vector step of stage 4 in this build: 16 with AVX-512, else 1 (scalar). */
int o2o_kernel_knn_vector_lanes(void) {
#if defined(__AVX512F__)
    return 16;
#else
    return 1;
#endif
}
