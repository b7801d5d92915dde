/* Batch-1 inference of a sequential appendix-A network (Conv blocks, LSTM layers, Dense
 * layers, optionally inside the window scaling) in one call: tremor_networks/compiled.py
 * turns the torch model into a program of ops and packed weights, network_run() executes it.
 *
 * Every layer is one kernel, y = b + W^T x: a Conv1D position is one over its window of
 * K x C_in contiguous inputs, an LSTM step one over [x_t; h_{t-1}], a Dense layer one over
 * its input. Outputs are padded to a multiple of 8 and the weights stored as [chunk][n_in]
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

/* Conv1D (valid) -> activation -> BatchNorm (scale, shift) -> MaxPool(pool), (T, C) in and out */
static void conv_block(int T_in, int C_in, int C_out, int C_pad, int K, int pool, int act, const float *in,
                       const float *W, const float *b, const float *bn_scale, const float *bn_shift, float *out,
                       float *scratch) {
    int T_out = (T_in - K + 1) / pool;
    float *best = scratch, *row = scratch + C_pad;
    for (int p = 0; p < T_out; p++) {
        for (int q = 0; q < pool; q++) {
            float *target = q == 0 ? best : row;
            matvec(W_F32, K * C_in, C_pad, W, in + (size_t)(p * pool + q) * C_in, b, NULL, target);
            activate(act, target, C_pad);
            for (int c = 0; c < C_pad; c++) target[c] = target[c] * bn_scale[c] + bn_shift[c];
            if (q > 0)
                for (int c = 0; c < C_pad; c++) best[c] = row[c] > best[c] ? row[c] : best[c];
        }
        memcpy(out + (size_t)p * C_out, best, (size_t)C_out * sizeof(float));
    }
}

/* LSTM(U), gates i, f, g, o each padded to Up; out (T, U); scratch: [x_t; h] (C_in + Up),
 * gates (4 Up), c (Up) */
static void lstm_layer(int T, int C_in, int U, int Up, const float *in, const float *W, const float *b,
                       float *out, float *scratch) {
    float *xh = scratch, *h = scratch + C_in, *gates = xh + C_in + Up, *c = gates + 4 * Up;
    memset(h, 0, (size_t)Up * sizeof(float));
    memset(c, 0, (size_t)Up * sizeof(float));
    for (int t = 0; t < T; t++) {
        memcpy(xh, in + (size_t)t * C_in, (size_t)C_in * sizeof(float));
        matvec(W_F32, C_in + Up, 4 * Up, W, xh, b, NULL, gates);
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
        case OP_DENSE:
            matvec(a[5], a[1], a[3], q[1], q[0], q[2], q[3], q[4]);
            activate(a[4], q[4], a[3]);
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
