/*
 * Memory-bound steps of the object-kernel MLP (o2o_core/inference/fast_kernel.py), fused
 * so each kernel point's row is touched once instead of once per torch op:
 *
 *   o2o_idw_layer1: h1[r] = relu(sum_l w[r, l] * A[idx[r, l]] + B[r mod m])
 *       the first layer of Conv_object with its scene half interpolated by eq. 1
 *       (A = W1s F_S on the n scene points, float32 or bfloat16; B = W1o F_O + b1 on the
 *       m kernel points), written as float32 or bfloat16 (round to nearest even, as torch
 *       converts);
 *   o2o_bias_relu_bf16: x = relu(x + b) in place on bfloat16 rows (the hidden layers'
 *       epilogue after a bias-free bf16 GEMM; torch's bf16 elementwise ops are slow);
 *   o2o_max_pool_bf16 / o2o_max_pool_f32: out[s, h] = max_j x[s, j, h] (the max-pool
 *       over the m kernel points of each seed; bf16 input, float32 output).
 *
 * Shapes are row-major; H is the hidden width (128 in both presets).  No allocation.
 *
 * With AVX-512 (F + BW) and H a multiple of 16, each function runs 16 channels per
 * instruction (``simd16`` variants).  They compute exactly what the scalar loops do: the
 * same multiplies and adds in the same order (no FMA; the library is built with
 * -ffp-contract=off), and the same integer round-to-nearest-even to bf16, so both paths
 * give bit-identical results (tested).
 */

#include <stdint.h>
#include <string.h>
#if defined(__AVX512F__) && defined(__AVX512BW__)
#include <immintrin.h>
#define O2O_SIMD16 1
#endif

static inline uint16_t to_bf16(float f) {
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    if ((u & 0x7fffffffu) > 0x7f800000u) return (uint16_t)((u >> 16) | 0x40u);   /* NaN stays NaN */
    u += 0x7fffu + ((u >> 16) & 1u);
    return (uint16_t)(u >> 16);
}

static inline float from_bf16(uint16_t b) {
    uint32_t u = (uint32_t)b << 16;
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}


#ifdef O2O_SIMD16
/* 16 bf16 values -> float32 (exact: bf16 is the top half of a float32). */
static inline __m512 load_bf16(const uint16_t *p) {
    return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(_mm256_loadu_si256((const __m256i *)p)), 16));
}

/* 16 float32 -> bf16 stored at p: to_bf16's rounding, lane by lane. */
static inline void store_bf16(uint16_t *p, __m512 v) {
    __m512i u = _mm512_castps_si512(v);
    __m512i odd = _mm512_and_si512(_mm512_srli_epi32(u, 16), _mm512_set1_epi32(1));
    __m512i rounded = _mm512_srli_epi32(_mm512_add_epi32(u, _mm512_add_epi32(_mm512_set1_epi32(0x7fff), odd)), 16);
    __m512i quiet = _mm512_or_si512(_mm512_srli_epi32(u, 16), _mm512_set1_epi32(0x40));
    __mmask16 nan = _mm512_cmpgt_epu32_mask(_mm512_and_si512(u, _mm512_set1_epi32(0x7fffffff)),
                                            _mm512_set1_epi32(0x7f800000));
    _mm256_storeu_si256((__m256i *)p, _mm512_cvtepi32_epi16(_mm512_mask_mov_epi32(rounded, nan, quiet)));
}

static inline __m512 load_a(const void *A, int a_bf16, int64_t row, int64_t H, int64_t h) {
    return a_bf16 ? load_bf16((const uint16_t *)A + row * H + h) : _mm512_loadu_ps((const float *)A + row * H + h);
}

/* o2o_idw_layer1 for H % 16 == 0, H <= 1024. */
static void idw_layer1_simd16(const int64_t *idx, const float *w, int64_t q, int t, const void *A, int a_bf16,
                              const float *B, int64_t m, int64_t H, void *out, int bf16) {
    const __m512 zero = _mm512_setzero_ps();
    for (int64_t r = 0; r < q; ++r) {
        const int64_t *ir = idx + r * t;
        const float *wr = w + r * t;
        const float *b = B + (r % m) * H;
        if (r + 8 < q)                      /* the gathered rows of a later kernel point */
            for (int l = 0; l < t; ++l)
                for (int64_t byte = 0; byte < H * (a_bf16 ? 2 : 4); byte += 64)
                    _mm_prefetch((const char *)A + idx[(r + 8) * t + l] * H * (a_bf16 ? 2 : 4) + byte, _MM_HINT_T0);
        for (int64_t h = 0; h < H; h += 16) {
            __m512 acc = _mm512_mul_ps(_mm512_set1_ps(wr[0]), load_a(A, a_bf16, ir[0], H, h));
            for (int l = 1; l < t; ++l)
                acc = _mm512_add_ps(acc, _mm512_mul_ps(_mm512_set1_ps(wr[l]), load_a(A, a_bf16, ir[l], H, h)));
            __m512 v = _mm512_add_ps(acc, _mm512_loadu_ps(b + h));
            v = _mm512_mask_mov_ps(zero, _mm512_cmp_ps_mask(v, zero, _CMP_GT_OQ), v);   /* v > 0 ? v : 0 */
            if (bf16) store_bf16((uint16_t *)out + r * H + h, v);
            else _mm512_storeu_ps((float *)out + r * H + h, v);
        }
    }
}

/* The max-pools for H % 16 == 0: x [c, m, H] (bfloat16 bits if bf16, else float32) ->
 * out [c, H] float32.  Blocks of 128 channels stay in registers while the m rows stream by
 * in memory order; each step is ``v > o ? v : o``, as the scalar loops. */
static void max_pool_simd16(const void *x, int bf16, int64_t c, int64_t m, int64_t H, float *out) {
    for (int64_t s = 0; s < c; ++s)
        for (int64_t h0 = 0; h0 < H; h0 += 128) {
            const int nv = (int)((H - h0 < 128 ? H - h0 : 128) / 16);
            const int64_t base = s * m * H + h0;
            __m512 o[8];
            for (int v = 0; v < nv; ++v)
                o[v] = bf16 ? load_bf16((const uint16_t *)x + base + 16 * v) : _mm512_loadu_ps((const float *)x + base + 16 * v);
            for (int64_t j = 1; j < m; ++j)
                for (int v = 0; v < nv; ++v) {
                    const int64_t at = base + j * H + 16 * v;
                    __m512 e = bf16 ? load_bf16((const uint16_t *)x + at) : _mm512_loadu_ps((const float *)x + at);
                    o[v] = _mm512_mask_mov_ps(o[v], _mm512_cmp_ps_mask(e, o[v], _CMP_GT_OQ), e);
                }
            for (int v = 0; v < nv; ++v) _mm512_storeu_ps(out + s * H + h0 + 16 * v, o[v]);
        }
}
#endif

/*
 * idx, w: [q, t] (int64 scene rows, float32 weights); A: [n, H] float32 (a_bf16 == 0) or
 * bfloat16 bits (a_bf16 != 0); B: [m, H] float32; out: [q, H] float32 (bf16 == 0) or
 * bfloat16 bits (bf16 != 0).  Row r uses B[r % m].  Returns 0, or -1 if H > 1024 or t < 1.
 */
int o2o_idw_layer1(const int64_t *idx, const float *w, int64_t q, int t, const void *A, int a_bf16,
                   const float *B, int64_t m, int64_t H, void *out, int bf16) {
    if (H > 1024 || t < 1 || m < 1) return -1;
#ifdef O2O_SIMD16
    if (H % 16 == 0) { idw_layer1_simd16(idx, w, q, t, A, a_bf16, B, m, H, out, bf16); return 0; }
#endif
    float acc[1024];
    for (int64_t r = 0; r < q; ++r) {
        const int64_t *ir = idx + r * t;
        const float *wr = w + r * t;
        for (int l = 0; l < t; ++l) {
            const float wl = wr[l];
            if (a_bf16) {
                const uint16_t *al = (const uint16_t *)A + ir[l] * H;
                if (l == 0) for (int64_t h = 0; h < H; ++h) acc[h] = wl * from_bf16(al[h]);
                else for (int64_t h = 0; h < H; ++h) acc[h] += wl * from_bf16(al[h]);
            } else {
                const float *al = (const float *)A + ir[l] * H;
                if (l == 0) for (int64_t h = 0; h < H; ++h) acc[h] = wl * al[h];
                else for (int64_t h = 0; h < H; ++h) acc[h] += wl * al[h];
            }
        }
        const float *b = B + (r % m) * H;
        if (bf16) {
            uint16_t *o = (uint16_t *)out + r * H;
            for (int64_t h = 0; h < H; ++h) {
                float v = acc[h] + b[h];
                o[h] = to_bf16(v > 0.0f ? v : 0.0f);
            }
        } else {
            float *o = (float *)out + r * H;
            for (int64_t h = 0; h < H; ++h) {
                float v = acc[h] + b[h];
                o[h] = v > 0.0f ? v : 0.0f;
            }
        }
    }
    return 0;
}

/* x: [rows, H] bfloat16 bits, in place: x = bf16(relu(x + b)), b: [H] float32. */
void o2o_bias_relu_bf16(uint16_t *x, int64_t rows, int64_t H, const float *b) {
#ifdef O2O_SIMD16
    if (H % 16 == 0) {
        const __m512 zero = _mm512_setzero_ps();
        for (int64_t r = 0; r < rows; ++r)
            for (int64_t h = 0; h < H; h += 16) {
                __m512 v = _mm512_add_ps(load_bf16(x + r * H + h), _mm512_loadu_ps(b + h));
                store_bf16(x + r * H + h, _mm512_mask_mov_ps(zero, _mm512_cmp_ps_mask(v, zero, _CMP_GT_OQ), v));
            }
        return;
    }
#endif
    for (int64_t r = 0; r < rows; ++r) {
        uint16_t *row = x + r * H;
        for (int64_t h = 0; h < H; ++h) {
            float v = from_bf16(row[h]) + b[h];
            row[h] = to_bf16(v > 0.0f ? v : 0.0f);
        }
    }
}

/* x: [c, m, H] bfloat16 bits -> out: [c, H] float32, the max over m. */
void o2o_max_pool_bf16(const uint16_t *x, int64_t c, int64_t m, int64_t H, float *out) {
#ifdef O2O_SIMD16
    if (H % 16 == 0) { max_pool_simd16(x, 1, c, m, H, out); return; }
#endif
    for (int64_t s = 0; s < c; ++s) {
        float *o = out + s * H;
        const uint16_t *xs = x + s * m * H;
        for (int64_t h = 0; h < H; ++h) o[h] = from_bf16(xs[h]);
        for (int64_t j = 1; j < m; ++j) {
            const uint16_t *row = xs + j * H;
            for (int64_t h = 0; h < H; ++h) {
                float v = from_bf16(row[h]);
                o[h] = v > o[h] ? v : o[h];
            }
        }
    }
}

/* x: [c, m, H] float32 -> out: [c, H] float32, the max over m. */
void o2o_max_pool_f32(const float *x, int64_t c, int64_t m, int64_t H, float *out) {
#ifdef O2O_SIMD16
    if (H % 16 == 0) { max_pool_simd16(x, 0, c, m, H, out); return; }
#endif
    for (int64_t s = 0; s < c; ++s) {
        float *o = out + s * H;
        const float *xs = x + s * m * H;
        for (int64_t h = 0; h < H; ++h) o[h] = xs[h];
        for (int64_t j = 1; j < m; ++j) {
            const float *row = xs + j * H;
            for (int64_t h = 0; h < H; ++h) o[h] = row[h] > o[h] ? row[h] : o[h];
        }
    }
}
