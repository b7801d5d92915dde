/* Batch-1 inference of a sequential appendix-A network (Conv blocks, LSTM layers, Dense
 * layers, optionally inside the window scaling) in one call: tremor_networks/compiled.py
 * turns the torch model into a program of ops and packed weights, network_run() executes it.
 *
 * Every layer is one kernel, y = b + W^T x: a Conv1D position is one over its window of
 * K x C_in contiguous inputs (two positions per pass, sharing each weight load), an LSTM
 * takes its input projections for all steps that way, then each step one over h_{t-1}, a
 * Dense layer one over its input. Outputs are padded to a multiple of 8 and the weights stored as [chunk][n_in]
 * [width] with chunks of 64, 32, 16, 8 outputs (compiled.py packs them in that order), so a
 * chunk's accumulators stay in registers for the whole pass over the inputs and its weights
 * are read once, in order. Weights of a Dense layer may be float16 (converted by F16C) or
 * int8 with one scale per output (y = b + scale (Q^T x)); activations stay float32.
 *
 * With AVX2 + FMA + F16C (a -march=native build on such a processor) the kernels use them,
 * and exp, tanh and the sigmoid are computed by a degree-6 polynomial of exp (relative error
 * about 2e-7) on eight lanes; without, plain C loops and the C library's expf / tanhf. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#if defined(__AVX2__) && defined(__FMA__) && defined(__F16C__)
#include <immintrin.h>
#define NK_SIMD 1
#else
#define NK_SIMD 0
#endif

#if defined(__GNUC__)
#define NK_INLINE static inline __attribute__((always_inline))
#else
#define NK_INLINE static inline
#endif

enum { ACT_LINEAR = 0, ACT_TANH = 1, ACT_RELU = 2, ACT_SIGMOID = 3, ACT_LEAKY = 4 };
enum { W_F32 = 0, W_F16 = 1, W_I8 = 2 };
enum { OP_WINDOW = 1, OP_CONV = 2, OP_LSTM = 3, OP_DENSE = 4, OP_COMBINE = 5 };
#define OP_INTS 8
#define OP_POINTERS 8
#define LEAKY_SLOPE 0.2f
#define SCALE_FLOOR 1e-6

int network_kernel_simd(void) { return NK_SIMD; }

/* ---- activations ---------------------------------------------------------------------- */

#if !NK_SIMD
static float half_to_float(uint16_t h) {
    uint32_t sign = (uint32_t)(h & 0x8000u) << 16, exponent = (h >> 10) & 0x1fu, mantissa = h & 0x3ffu, bits;
    if (exponent == 0x1fu) {
        bits = sign | 0x7f800000u | (mantissa << 13);
    } else if (exponent != 0) {
        bits = sign | ((exponent + 112u) << 23) | (mantissa << 13);
    } else if (mantissa == 0) {
        bits = sign;
    } else {   /* subnormal: normalise */
        exponent = 113u;
        while (!(mantissa & 0x400u)) { mantissa <<= 1; exponent--; }
        bits = sign | (exponent << 23) | ((mantissa & 0x3ffu) << 13);
    }
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static float act_scalar(int act, float x) {
    switch (act) {
    case ACT_TANH: return tanhf(x);
    case ACT_RELU: return x > 0.0f ? x : 0.0f;
    case ACT_SIGMOID: return 1.0f / (1.0f + expf(-x));
    case ACT_LEAKY: return x > 0.0f ? x : LEAKY_SLOPE * x;
    default: return x;
    }
}
#endif

#if NK_SIMD
NK_INLINE __m256 exp8(__m256 x) {
    const __m256 one = _mm256_set1_ps(1.0f);
    x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-87.33654f)), _mm256_set1_ps(88.37626f));
    __m256 n = _mm256_floor_ps(_mm256_fmadd_ps(x, _mm256_set1_ps(1.44269504088896341f), _mm256_set1_ps(0.5f)));
    x = _mm256_fnmadd_ps(n, _mm256_set1_ps(0.693359375f), x);
    x = _mm256_fnmadd_ps(n, _mm256_set1_ps(-2.12194440e-4f), x);
    __m256 y = _mm256_set1_ps(1.9875691500e-4f);
    y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(1.3981999507e-3f));
    y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(8.3334519073e-3f));
    y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(4.1665795894e-2f));
    y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(1.6666665459e-1f));
    y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(5.0000001201e-1f));
    y = _mm256_fmadd_ps(y, _mm256_mul_ps(x, x), _mm256_add_ps(x, one));
    __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
    return _mm256_mul_ps(y, _mm256_castsi256_ps(e));
}

NK_INLINE __m256 sigmoid8(__m256 x) {
    const __m256 one = _mm256_set1_ps(1.0f);
    return _mm256_div_ps(one, _mm256_add_ps(one, exp8(_mm256_sub_ps(_mm256_setzero_ps(), x))));
}

NK_INLINE __m256 tanh8(__m256 x) {   /* 1 - 2 / (exp(2x) + 1): exact limits, absolute error ~1e-7 */
    const __m256 one = _mm256_set1_ps(1.0f);
    __m256 e = exp8(_mm256_add_ps(x, x));
    return _mm256_sub_ps(one, _mm256_div_ps(_mm256_set1_ps(2.0f), _mm256_add_ps(e, one)));
}

NK_INLINE __m256 act8(int act, __m256 x) {
    switch (act) {
    case ACT_TANH: return tanh8(x);
    case ACT_RELU: return _mm256_max_ps(x, _mm256_setzero_ps());
    case ACT_SIGMOID: return sigmoid8(x);
    case ACT_LEAKY: return _mm256_max_ps(x, _mm256_mul_ps(x, _mm256_set1_ps(LEAKY_SLOPE)));
    default: return x;
    }
}
#endif

/* y[0:n] = act(y[0:n]), n a multiple of 8 */
static void activate(int act, float *y, int n) {
    if (act == ACT_LINEAR) return;
#if NK_SIMD
    for (int i = 0; i < n; i += 8) _mm256_storeu_ps(y + i, act8(act, _mm256_loadu_ps(y + i)));
#else
    for (int i = 0; i < n; i++) y[i] = act_scalar(act, y[i]);
#endif
}

/* ---- y = b + W^T x ---------------------------------------------------------------------- */

#if NK_SIMD
/* one chunk of NV x 8 outputs; NV a constant at every call, so acc[] lives in registers */
NK_INLINE void chunk(int NV, int fmt, int n_in, const void *W, const float *x, const float *b,
                     const float *scale, float *y) {
    __m256 acc[8];
    for (int k = 0; k < NV; k++) acc[k] = fmt == W_I8 ? _mm256_setzero_ps() : _mm256_loadu_ps(b + 8 * k);
    if (fmt == W_F32) {
        const float *w = (const float *)W;
        for (int j = 0; j < n_in; j++, w += 8 * NV) {
            __m256 v = _mm256_broadcast_ss(x + j);
            for (int k = 0; k < NV; k++) acc[k] = _mm256_fmadd_ps(v, _mm256_loadu_ps(w + 8 * k), acc[k]);
        }
    } else if (fmt == W_F16) {
        const uint16_t *w = (const uint16_t *)W;
        for (int j = 0; j < n_in; j++, w += 8 * NV) {
            __m256 v = _mm256_broadcast_ss(x + j);
            for (int k = 0; k < NV; k++)
                acc[k] = _mm256_fmadd_ps(v, _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)(w + 8 * k))), acc[k]);
        }
    } else {
        const int8_t *w = (const int8_t *)W;
        for (int j = 0; j < n_in; j++, w += 8 * NV) {
            __m256 v = _mm256_broadcast_ss(x + j);
            for (int k = 0; k < NV; k++) {
                __m256i q = _mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)(w + 8 * k)));
                acc[k] = _mm256_fmadd_ps(v, _mm256_cvtepi32_ps(q), acc[k]);
            }
        }
        for (int k = 0; k < NV; k++)
            acc[k] = _mm256_fmadd_ps(_mm256_loadu_ps(scale + 8 * k), acc[k], _mm256_loadu_ps(b + 8 * k));
    }
    for (int k = 0; k < NV; k++) _mm256_storeu_ps(y + 8 * k, acc[k]);
}
#else
static void chunk(int NV, int fmt, int n_in, const void *W, const float *x, const float *b,
                  const float *scale, float *y) {
    int width = 8 * NV;
    for (int o = 0; o < width; o++) y[o] = fmt == W_I8 ? 0.0f : b[o];
    for (int j = 0; j < n_in; j++) {
        float v = x[j];
        size_t row = (size_t)j * width;
        if (fmt == W_F32) {
            const float *w = (const float *)W + row;
            for (int o = 0; o < width; o++) y[o] += v * w[o];
        } else if (fmt == W_F16) {
            const uint16_t *w = (const uint16_t *)W + row;
            for (int o = 0; o < width; o++) y[o] += v * half_to_float(w[o]);
        } else {
            const int8_t *w = (const int8_t *)W + row;
            for (int o = 0; o < width; o++) y[o] += v * (float)w[o];
        }
    }
    if (fmt == W_I8)
        for (int o = 0; o < width; o++) y[o] = b[o] + scale[o] * y[o];
}
#endif

#if NK_SIMD
NK_INLINE __m256 load_weights(int fmt, const void *w, int k) {
    if (fmt == W_F32) return _mm256_loadu_ps((const float *)w + 8 * k);
    if (fmt == W_F16) return _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)((const uint16_t *)w + 8 * k)));
    return _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)((const int8_t *)w + 8 * k))));
}

/* two inputs at once through NV x 8 outputs (NV <= 4) of a chunk whose rows are ld weights
 * apart: each weight loaded (and converted) once for both */
NK_INLINE void chunk2(int NV, int fmt, int n_in, int ld, const void *W, const float *x0, const float *x1,
                      const float *b, const float *scale, float *y0, float *y1) {
    __m256 a0[4], a1[4];
    size_t step = (size_t)ld * (fmt == W_F32 ? 4 : fmt == W_F16 ? 2 : 1);
    const char *w = (const char *)W;
    for (int k = 0; k < NV; k++) a0[k] = a1[k] = fmt == W_I8 ? _mm256_setzero_ps() : _mm256_loadu_ps(b + 8 * k);
    for (int j = 0; j < n_in; j++, w += step) {
        __m256 v0 = _mm256_broadcast_ss(x0 + j), v1 = _mm256_broadcast_ss(x1 + j);
        for (int k = 0; k < NV; k++) {
            __m256 wk = load_weights(fmt, w, k);
            a0[k] = _mm256_fmadd_ps(v0, wk, a0[k]);
            a1[k] = _mm256_fmadd_ps(v1, wk, a1[k]);
        }
    }
    for (int k = 0; k < NV; k++) {
        if (fmt == W_I8) {
            __m256 sk = _mm256_loadu_ps(scale + 8 * k), bk = _mm256_loadu_ps(b + 8 * k);
            a0[k] = _mm256_fmadd_ps(sk, a0[k], bk);
            a1[k] = _mm256_fmadd_ps(sk, a1[k], bk);
        }
        _mm256_storeu_ps(y0 + 8 * k, a0[k]);
        _mm256_storeu_ps(y1 + 8 * k, a1[k]);
    }
}
#endif

static size_t element_size(int fmt) { return fmt == W_F32 ? 4 : fmt == W_F16 ? 2 : 1; }

/* y[0:n_pad] = b + W^T x over chunks of 64, 32, 16, 8 outputs (n_pad a multiple of 8) */
static void matvec(int fmt, int n_in, int n_pad, const void *W, const float *x, const float *b,
                   const float *scale, float *y) {
    const char *w = (const char *)W;
    size_t size = element_size(fmt);
    int o = 0;
#define SCALE (scale ? scale + o : NULL)
    for (; n_pad - o >= 64; o += 64, w += (size_t)n_in * 64 * size)
        chunk(8, fmt, n_in, w, x, b + o, SCALE, y + o);
    if (n_pad - o >= 32) { chunk(4, fmt, n_in, w, x, b + o, SCALE, y + o); o += 32; w += (size_t)n_in * 32 * size; }
    if (n_pad - o >= 16) { chunk(2, fmt, n_in, w, x, b + o, SCALE, y + o); o += 16; w += (size_t)n_in * 16 * size; }
    if (n_pad - o >= 8) chunk(1, fmt, n_in, w, x, b + o, SCALE, y + o);
#undef SCALE
}

/* Y[r] = b + W^T X[r] for rows r < rows (X rows x_stride apart, Y rows n_pad apart), two rows per
 * pass over the weights */
static void matmul(int rows, int fmt, int n_in, int n_pad, const void *W, const float *X, size_t x_stride,
                   const float *b, const float *scale, float *Y) {
    int r = 0;
#if NK_SIMD
    size_t size = element_size(fmt);
    for (; r + 1 < rows; r += 2) {
        const float *x0 = X + (size_t)r * x_stride, *x1 = x0 + x_stride;
        const char *w = (const char *)W;
        float *y0 = Y + (size_t)r * n_pad, *y1 = y0 + n_pad;
        for (int o = 0; o < n_pad;) {
            int width = n_pad - o >= 64 ? 64 : n_pad - o >= 32 ? 32 : n_pad - o >= 16 ? 16 : 8;
            for (int part = 0; part < width; part += 32) {
                int q = o + part;
                const float *sq = scale ? scale + q : NULL;
                if (width - part >= 32)
                    chunk2(4, fmt, n_in, width, w + part * size, x0, x1, b + q, sq, y0 + q, y1 + q);
                else if (width == 16) chunk2(2, fmt, n_in, width, w, x0, x1, b + q, sq, y0 + q, y1 + q);
                else chunk2(1, fmt, n_in, width, w, x0, x1, b + q, sq, y0 + q, y1 + q);
            }
            w += (size_t)n_in * width * size;
            o += width;
        }
    }
#endif
    for (; r < rows; r++) matvec(fmt, n_in, n_pad, W, X + (size_t)r * x_stride, b, scale, Y + (size_t)r * n_pad);
}

/* ---- layers ---------------------------------------------------------------------------- */

/* z = (x - m) / s, s the RMS about the mean m (with the floor); ms = (m, s) */
static void window_scale(int T, const float *x, float *z, float *ms) {
    double sum = 0.0, squares = 0.0;
    for (int t = 0; t < T; t++) sum += x[t];
    double m = sum / T;
    for (int t = 0; t < T; t++) squares += (x[t] - m) * (x[t] - m);
    double s = sqrt(squares / T + SCALE_FLOOR * SCALE_FLOOR);
    for (int t = 0; t < T; t++) z[t] = (float)((x[t] - m) / s);
    ms[0] = (float)m;
    ms[1] = (float)s;
}

/* Conv1D (valid) -> activation -> BatchNorm (scale, shift) -> MaxPool(pool), (T, C) in and out;
 * scratch: the (T_conv, C_pad) convolution before pooling */
static void conv_block(int T_in, int C_in, int C_out, int C_pad, int K, int pool, int act, const float *in,
                       const float *W, const float *b, const float *bn_scale, const float *bn_shift, float *out,
                       float *scratch) {
    int T_out = (T_in - K + 1) / pool, T_conv = T_out * pool;
    matmul(T_conv, W_F32, K * C_in, C_pad, W, in, (size_t)C_in, b, NULL, scratch);
    activate(act, scratch, T_conv * C_pad);
    for (int p = 0; p < T_out; p++) {
        float *best = scratch + (size_t)p * pool * C_pad;
        for (int c = 0; c < C_pad; c++) best[c] = best[c] * bn_scale[c] + bn_shift[c];
        for (int q = 1; q < pool; q++) {
            const float *row = best + (size_t)q * C_pad;
            for (int c = 0; c < C_pad; c++) {
                float v = row[c] * bn_scale[c] + bn_shift[c];
                best[c] = v > best[c] ? v : best[c];
            }
        }
        memcpy(out + (size_t)p * C_out, best, (size_t)C_out * sizeof(float));
    }
}

/* LSTM(U), gates i, f, g, o each padded to Up; W: the packed input weights (C_in rows), then
 * the packed recurrent ones (Up rows); out (T, U); scratch: the input projections (T, 4 Up),
 * h (Up), c (Up), gates (4 Up) */
static void lstm_layer(int T, int C_in, int U, int Up, const float *in, const float *W, const float *b,
                       float *out, float *scratch) {
    int G = 4 * Up;
    float *projection = scratch, *h = scratch + (size_t)T * G, *c = h + Up, *gates = c + Up;
    memset(h, 0, (size_t)Up * sizeof(float));
    memset(c, 0, (size_t)Up * sizeof(float));
    matmul(T, W_F32, C_in, G, W, in, (size_t)C_in, b, NULL, projection);
    for (int t = 0; t < T; t++) {
        matvec(W_F32, Up, G, W + (size_t)C_in * G, h, projection + (size_t)t * G, NULL, gates);
#if NK_SIMD
        for (int u = 0; u < Up; u += 8) {
            __m256 i = sigmoid8(_mm256_loadu_ps(gates + u)), f = sigmoid8(_mm256_loadu_ps(gates + Up + u));
            __m256 g = tanh8(_mm256_loadu_ps(gates + 2 * Up + u)), o = sigmoid8(_mm256_loadu_ps(gates + 3 * Up + u));
            __m256 cell = _mm256_fmadd_ps(f, _mm256_loadu_ps(c + u), _mm256_mul_ps(i, g));
            _mm256_storeu_ps(c + u, cell);
            _mm256_storeu_ps(h + u, _mm256_mul_ps(o, tanh8(cell)));
        }
#else
        for (int u = 0; u < Up; u++) {
            float i = act_scalar(ACT_SIGMOID, gates[u]), f = act_scalar(ACT_SIGMOID, gates[Up + u]);
            float g = tanhf(gates[2 * Up + u]), o = act_scalar(ACT_SIGMOID, gates[3 * Up + u]);
            c[u] = f * c[u] + i * g;
            h[u] = o * tanhf(c[u]);
        }
#endif
        memcpy(out + (size_t)t * U, h, (size_t)U * sizeof(float));
    }
}

/* mode 0: y = m + s (base + head) (H); mode 1: y = [m, s, base (H), h (F)] */
static void combine(int H, int mode, int F, const float *ms, const float *base, const float *head, float *y) {
    if (mode == 0) {
        for (int k = 0; k < H; k++) y[k] = ms[0] + ms[1] * ((base ? base[k] : 0.0f) + head[k]);
    } else {
        y[0] = ms[0];
        y[1] = ms[1];
        for (int k = 0; k < H; k++) y[2 + k] = base ? base[k] : 0.0f;
        memcpy(y + 2 + H, head, (size_t)F * sizeof(float));
    }
}

/* Run ``n_ops`` ops: op k's integers are ops[8k .. 8k+7], its buffers p[8k .. 8k+7] (compiled.py
 * lists both). Returns 0, or 1 + the index of an op with an unknown code. */
int network_run(const int32_t *ops, int32_t n_ops, void *const *p) {
    for (int k = 0; k < n_ops; k++) {
        const int32_t *a = ops + OP_INTS * k;
        void *const *q = p + OP_POINTERS * k;
        switch (a[0]) {
        case OP_WINDOW:
            window_scale(a[1], q[0], q[1], q[2]);
            break;
        case OP_CONV:
            conv_block(a[1], a[2], a[3], a[4], a[5], a[6], a[7], q[0], q[1], q[2], q[3], q[4], q[5], q[6]);
            break;
        case OP_LSTM:
            lstm_layer(a[1], a[2], a[3], a[4], q[0], q[1], q[2], q[3], q[4]);
            break;
        case OP_DENSE:   /* a[6] rows, a[7] floats apart at the input, a[3] at the output */
            matmul(a[6], a[5], a[1], a[3], q[1], q[0], (size_t)a[7], q[2], q[3], q[4]);
            activate(a[4], q[4], a[6] * a[3]);
            break;
        case OP_COMBINE:
            combine(a[1], a[2], a[3], q[0], q[1], q[2], q[3]);
            break;
        default:
            return 1 + k;
        }
    }
    return 0;
}
