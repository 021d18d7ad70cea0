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
 */

#include <stdint.h>
#include <string.h>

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

/*
 * idx, w: [q, t] (int64 scene rows, float32 weights); A: [n, H] float32 (a_bf16 == 0) or
 * bfloat16 bits (a_bf16 != 0); B: [m, H] float32; out: [q, H] float32 (bf16 == 0) or
 * bfloat16 bits (bf16 != 0).  Row r uses B[r % m].  Returns 0, or -1 if H > 1024 or t < 1.
 */
int o2o_idw_layer1(const int64_t *idx, const float *w, int64_t q, int t, const void *A, int a_bf16,
                   const float *B, int64_t m, int64_t H, void *out, int bf16) {
    if (H > 1024 || t < 1 || m < 1) return -1;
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
