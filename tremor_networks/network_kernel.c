/* Batch-1 inference of a sequential appendix-A network (Conv blocks, LSTM layers, Dense
 * layers, optionally inside the window scaling) in one call: tremor_networks/compiled.py
 * turns the torch model into a program of ops and packed weights, network_run() executes it.
 *
 * Every layer is one kernel, y = b + W^T x: a Conv1D position is one over its window of
 * K x C_in contiguous inputs (two positions per pass, sharing each weight load), an LSTM
 * takes its input projections for all steps that way, then each step one over h_{t-1}, a
 * Dense layer one over its input; a Dense layer fed by an LSTM layer sums each step's outputs
 * right after the step (OP_LSTM_DENSE).
 * Outputs are padded to a multiple of 8 and the weights stored as [chunk][n_in][width] with
 * chunks of 64, 32, 16, 8 outputs (compiled.py packs them in that order), so a chunk's
 * accumulators stay in registers for the whole pass over the inputs and its weights are
 * read once, in order. Weights of a Dense layer may be float16 (converted by F16C), or int8
 * with one scale per output, y = b + scale sx (Q^T q): the input quantised per call to int8,
 * x = sx q, and the products summed exactly in int32 by AVX2's byte multiply-adds, the
 * weights of a chunk stored [quad of inputs][width][4]. Other activations stay float32.
 *
 * With AVX2 + FMA + F16C (a -march=native build on such a processor) the kernels use them,
 * and exp, tanh and the sigmoid are computed by a degree-6 polynomial of exp (relative error
 * about 2e-7) on eight lanes; without, plain C loops and the C
 * library's expf / tanhf. NaN propagates through every op, as in torch. */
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
#define NK_NOINLINE __attribute__((noinline))   /* its own registers: the hot loops around it keep theirs */
#else
#define NK_INLINE static inline
#define NK_NOINLINE
#endif

enum { ACT_LINEAR = 0, ACT_TANH = 1, ACT_RELU = 2, ACT_SIGMOID = 3, ACT_LEAKY = 4 };
enum { W_F32 = 0, W_F16 = 1, W_I8 = 2 };
enum { OP_WINDOW = 1, OP_CONV = 2, OP_LSTM = 3, OP_DENSE = 4, OP_COMBINE = 5, OP_LSTM_DENSE = 6 };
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
    case ACT_RELU: return x < 0.0f ? 0.0f : x;   /* NaN stays NaN */
    case ACT_SIGMOID: return 1.0f / (1.0f + expf(-x));
    case ACT_LEAKY: return x < 0.0f ? LEAKY_SLOPE * x : x;
    default: return x;
    }
}
#endif

#if NK_SIMD
NK_INLINE __m256 exp8(__m256 x) {
    const __m256 one = _mm256_set1_ps(1.0f);
    /* the bound first: max / min return their second operand where one is NaN, so NaN stays NaN */
    x = _mm256_min_ps(_mm256_set1_ps(88.37626f), _mm256_max_ps(_mm256_set1_ps(-87.33654f), x));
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
    case ACT_RELU: return _mm256_max_ps(_mm256_setzero_ps(), x);   /* NaN stays NaN */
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
/* one chunk of NV x 8 outputs of float32 or float16 weights; NV a constant at every call, so
 * acc[] lives in registers */
NK_INLINE void chunk(int NV, int fmt, int n_in, const void *W, const float *x, const float *b, float *y) {
    __m256 acc[8];
    for (int k = 0; k < NV; k++) acc[k] = _mm256_loadu_ps(b + 8 * k);
    if (fmt == W_F32) {
        const float *w = (const float *)W;
        for (int j = 0; j < n_in; j++, w += 8 * NV) {
            __m256 v = _mm256_broadcast_ss(x + j);
            for (int k = 0; k < NV; k++) acc[k] = _mm256_fmadd_ps(v, _mm256_loadu_ps(w + 8 * k), acc[k]);
        }
    } else {
        const uint16_t *w = (const uint16_t *)W;
        for (int j = 0; j < n_in; j++, w += 8 * NV) {
            __m256 v = _mm256_broadcast_ss(x + j);
            for (int k = 0; k < NV; k++)
                acc[k] = _mm256_fmadd_ps(v, _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)(w + 8 * k))), acc[k]);
        }
    }
    for (int k = 0; k < NV; k++) _mm256_storeu_ps(y + 8 * k, acc[k]);
}

/* one chunk of NV x 8 outputs of int8 weights against int8 inputs, in quads of inputs: the
 * input's magnitudes (unsigned) times the weights with the input's signs (sign), pairs summed
 * in 16 bits (maddubs: at most 2 x 127 x 127, no saturation), then the four in 32 bits
 * (madd with ones), exactly in int32 (the input's range keeps the whole sum inside it);
 * y = b + scale sx acc. quads: the n_quads signed quads, then their magnitudes. */
NK_INLINE void chunk_q(int NV, int n_quads, const int8_t *w, const int32_t *quads, const float *b,
                       const float *scale, float sx, float *y) {
    const int32_t *magnitudes = quads + n_quads;
    const __m256i ones = _mm256_set1_epi16(1);
    __m256i acc[8];
    for (int k = 0; k < NV; k++) acc[k] = _mm256_setzero_si256();
    for (int j = 0; j < n_quads; j++, w += 32 * NV) {
        __m256i sign = _mm256_set1_epi32(quads[j]), magnitude = _mm256_set1_epi32(magnitudes[j]);
        for (int k = 0; k < NV; k++) {
            __m256i signed_w = _mm256_sign_epi8(_mm256_loadu_si256((const __m256i *)(w + 32 * k)), sign);
            acc[k] = _mm256_add_epi32(acc[k], _mm256_madd_epi16(_mm256_maddubs_epi16(magnitude, signed_w), ones));
        }
    }
    __m256 s = _mm256_set1_ps(sx);
    for (int k = 0; k < NV; k++)
        _mm256_storeu_ps(y + 8 * k, _mm256_fmadd_ps(_mm256_mul_ps(_mm256_loadu_ps(scale + 8 * k), s),
                                                    _mm256_cvtepi32_ps(acc[k]), _mm256_loadu_ps(b + 8 * k)));
}
#else
static void chunk(int NV, int fmt, int n_in, const void *W, const float *x, const float *b, float *y) {
    int width = 8 * NV;
    for (int o = 0; o < width; o++) y[o] = b[o];
    for (int j = 0; j < n_in; j++) {
        float v = x[j];
        size_t row = (size_t)j * width;
        if (fmt == W_F32) {
            const float *w = (const float *)W + row;
            for (int o = 0; o < width; o++) y[o] += v * w[o];
        } else {
            const uint16_t *w = (const uint16_t *)W + row;
            for (int o = 0; o < width; o++) y[o] += v * half_to_float(w[o]);
        }
    }
}

static void chunk_q(int NV, int n_quads, const int8_t *w, const int32_t *quads, const float *b,
                    const float *scale, float sx, float *y) {
    int width = 8 * NV;
    const int8_t *x = (const int8_t *)quads;
    for (int o = 0; o < width; o++) {
        int32_t acc = 0;
        for (int j = 0; j < 4 * n_quads; j++) acc += (int32_t)w[(size_t)(j / 4) * 4 * width + 4 * o + j % 4] * x[j];
        y[o] = b[o] + scale[o] * sx * (float)acc;
    }
}
#endif

#if NK_SIMD
NK_INLINE __m256 load_weights(int fmt, const void *w, int k) {
    if (fmt == W_F32) return _mm256_loadu_ps((const float *)w + 8 * k);
    return _mm256_cvtph_ps(_mm_loadu_si128((const __m128i *)((const uint16_t *)w + 8 * k)));
}

/* two inputs at once through NV x 8 outputs (NV <= 4) of a chunk whose rows are ld weights
 * apart: each weight loaded (and converted) once for both */
NK_INLINE void chunk2(int NV, int fmt, int n_in, int ld, const void *W, const float *x0, const float *x1,
                      const float *b, float *y0, float *y1) {
    __m256 a0[4], a1[4];
    size_t step = (size_t)ld * (fmt == W_F32 ? 4 : 2);
    const char *w = (const char *)W;
    for (int k = 0; k < NV; k++) a0[k] = a1[k] = _mm256_loadu_ps(b + 8 * k);
    for (int j = 0; j < n_in; j++, w += step) {
        __m256 v0 = _mm256_broadcast_ss(x0 + j), v1 = _mm256_broadcast_ss(x1 + j);
        for (int k = 0; k < NV; k++) {
            __m256 wk = load_weights(fmt, w, k);
            a0[k] = _mm256_fmadd_ps(v0, wk, a0[k]);
            a1[k] = _mm256_fmadd_ps(v1, wk, a1[k]);
        }
    }
    for (int k = 0; k < NV; k++) {
        _mm256_storeu_ps(y0 + 8 * k, a0[k]);
        _mm256_storeu_ps(y1 + 8 * k, a1[k]);
    }
}
#endif

static size_t element_size(int fmt) { return fmt == W_F32 ? 4 : fmt == W_F16 ? 2 : 1; }

/* y[0:n_pad] = b + W[first:first+rows]^T x over chunks of 64, 32, 16, 8 outputs (n_pad a
 * multiple of 8) of weights W with n_in rows, float32 or float16: rows ``first`` on of each
 * chunk (b may be y: a sum carried on over further rows, each output by the same chain of
 * FMAs as one pass over all of them) */
static void matvec_rows(int fmt, int n_in, int first, int rows, int n_pad, const void *W, const float *x,
                        const float *b, float *y) {
    const char *w = (const char *)W;
    size_t size = element_size(fmt);
    int o = 0;
    for (; n_pad - o >= 64; o += 64, w += (size_t)n_in * 64 * size)
        chunk(8, fmt, rows, w + (size_t)first * 64 * size, x, b + o, y + o);
    if (n_pad - o >= 32) {
        chunk(4, fmt, rows, w + (size_t)first * 32 * size, x, b + o, y + o);
        o += 32;
        w += (size_t)n_in * 32 * size;
    }
    if (n_pad - o >= 16) {
        chunk(2, fmt, rows, w + (size_t)first * 16 * size, x, b + o, y + o);
        o += 16;
        w += (size_t)n_in * 16 * size;
    }
    if (n_pad - o >= 8) chunk(1, fmt, rows, w + (size_t)first * 8 * size, x, b + o, y + o);
}

/* y[0:n_pad] = b + W^T x (matvec_rows over all rows) */
static void matvec(int fmt, int n_in, int n_pad, const void *W, const float *x, const float *b, float *y) {
    matvec_rows(fmt, n_in, 0, n_in, n_pad, W, x, b, y);
}

/* Y[r] = b + W^T X[r] for rows r < rows (X rows x_stride apart, Y rows n_pad apart), two rows per
 * pass over the weights; float32 or float16 weights */
static void matmul(int rows, int fmt, int n_in, int n_pad, const void *W, const float *X, size_t x_stride,
                   const float *b, float *Y) {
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
                if (width - part >= 32) chunk2(4, fmt, n_in, width, w + part * size, x0, x1, b + q, y0 + q, y1 + q);
                else if (width == 16) chunk2(2, fmt, n_in, width, w, x0, x1, b + q, y0 + q, y1 + q);
                else chunk2(1, fmt, n_in, width, w, x0, x1, b + q, y0 + q, y1 + q);
            }
            w += (size_t)n_in * width * size;
            o += width;
        }
    }
#endif
    for (; r < rows; r++) matvec(fmt, n_in, n_pad, W, X + (size_t)r * x_stride, b, Y + (size_t)r * n_pad);
}

/* The largest |q| of an int8 input to n int8 weights (|w| <= 127) whose sum stays inside int32 */
static int input_levels(int n) {
    long long levels = 2147483647LL / (127LL * (n > 0 ? n : 1));
    return (int)(levels < 127 ? levels : 127);
}

/* q[0:n4] = x / sx rounded to nearest (even), sx = max |x| / input_levels(n4) (0 for x = 0),
 * zero-padded to n4, a multiple of 4, then q[n4:2 n4] = |q[0:n4]|; returns sx, NaN where x
 * has a non-finite value */
static float quantise_input(int n, const float *x, int8_t *q) {
    int n4 = (n + 3) / 4 * 4, i = 0;
    float largest = 0.0f, levels = (float)input_levels(n4);
    int finite = 1;
#if NK_SIMD
    const __m256 magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
    __m256 top = _mm256_setzero_ps(), bad = _mm256_setzero_ps();
    for (; i + 8 <= n; i += 8) {
        __m256 v = _mm256_loadu_ps(x + i), zero = _mm256_mul_ps(v, _mm256_setzero_ps());   /* NaN for inf, NaN */
        top = _mm256_max_ps(top, _mm256_and_ps(v, magnitude));
        bad = _mm256_or_ps(bad, _mm256_cmp_ps(zero, zero, _CMP_UNORD_Q));
    }
    float lanes[8];
    _mm256_storeu_ps(lanes, top);
    for (int k = 0; k < 8; k++) largest = lanes[k] > largest ? lanes[k] : largest;
    finite = _mm256_movemask_ps(bad) == 0;
#endif
    for (int k = i; k < n; k++) {
        float a = fabsf(x[k]);
        largest = a > largest ? a : largest;
        finite &= x[k] - x[k] == 0.0f;
    }
    if (!finite) return NAN;
    memset(q, 0, 2 * (size_t)n4);
    if (largest == 0.0f) return 0.0f;
    float inverse = levels / largest;
    i = 0;
#if NK_SIMD
    __m256 scale = _mm256_set1_ps(inverse);
    const __m256i order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);   /* undo the packs' lane order */
    for (; i + 32 <= n; i += 32) {   /* round (the default mode: to nearest even), pack to 8 bits */
        __m256i a = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(x + i), scale));
        __m256i b = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(x + i + 8), scale));
        __m256i c = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(x + i + 16), scale));
        __m256i d = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(x + i + 24), scale));
        __m256i bytes = _mm256_permutevar8x32_epi32(
            _mm256_packs_epi16(_mm256_packs_epi32(a, b), _mm256_packs_epi32(c, d)), order);
        _mm256_storeu_si256((__m256i *)(q + i), bytes);
        _mm256_storeu_si256((__m256i *)(q + n4 + i), _mm256_abs_epi8(bytes));
    }
#endif
    for (; i < n; i++) {
        int v = (int)lrintf(x[i] * inverse);
        q[i] = (int8_t)v;
        q[n4 + i] = (int8_t)(v < 0 ? -v : v);
    }
    return largest / levels;
}

/* Y[r] = b + scale (Q^T X[r]) for int8 weights Q, each row X[r] quantised to int8 first (into
 * q: 2 n4 bytes, n4 = n_in rounded up to 4); the weights of each chunk stored [quad of
 * inputs][output][4] */
static void matmul_q(int rows, int n_in, int n_pad, const int8_t *W, const float *X, size_t x_stride,
                     const float *b, const float *scale, float *Y, int8_t *q) {
    int n_quads = (n_in + 3) / 4;
    for (int r = 0; r < rows; r++) {
        float sx = quantise_input(n_in, X + (size_t)r * x_stride, q), *y = Y + (size_t)r * n_pad;
        const int32_t *quads = (const int32_t *)q;
        const int8_t *w = W;
        int o = 0;
        for (; n_pad - o >= 64; o += 64, w += (size_t)n_quads * 256) chunk_q(8, n_quads, w, quads, b + o, scale + o, sx, y + o);
        if (n_pad - o >= 32) { chunk_q(4, n_quads, w, quads, b + o, scale + o, sx, y + o); o += 32; w += (size_t)n_quads * 128; }
        if (n_pad - o >= 16) { chunk_q(2, n_quads, w, quads, b + o, scale + o, sx, y + o); o += 16; w += (size_t)n_quads * 64; }
        if (n_pad - o >= 8) chunk_q(1, n_quads, w, quads, b + o, scale + o, sx, y + o);
    }
}

/* ---- reuse along a stream ------------------------------------------------------------- */

/* Rows that depend on one input row each (a Conv position's activated, normalised output, an
 * LSTM step's input projection) stay valid when the input moves on by whole rows: a stream's
 * next window is its last one moved on by one sample. An op with a state keeps, for each of
 * up to MAX_STORES earlier inputs, a copy of the input and its rows in a ring; an input equal
 * to a kept one moved on by one row (compared bit for bit) reuses that store's rows and
 * computes only its new last row, by the same kernel with the same sums as a full pass, so
 * the result is the same to the bit. Behind a MaxPool of p samples the rows move on once
 * every p samples: p stores, one per phase. State buffer: a StoreHeader, then per store
 * the input (n_in floats) and the rows (rows x width floats). */
#define MAX_STORES 4
typedef struct {
    int32_t stores, clock, valid[MAX_STORES], start[MAX_STORES], stamp[MAX_STORES], reused, unused;
} StoreHeader;
#define HEADER_FLOATS ((int)(sizeof(StoreHeader) / sizeof(float)))

typedef struct {
    float *input, *rows;   /* the store's input copy and its ring of rows */
    int start;             /* the ring's first row */
    int reuse;             /* 1: the rows but the last are valid (move the ring on and compute that one) */
} Store;

/* The store to use for ``in`` (n_in floats, rows of row_in floats; its ring rows x width):
 * one whose input ``in`` is, moved on by one row (its ring moved on), else the least recently
 * used (its ring from 0); store_done then keeps ``in`` in it. */
static Store store_for(float *state, const float *in, size_t n_in, size_t row_in, int rows, size_t width, int *index) {
    StoreHeader *h = (StoreHeader *)state;
    size_t size = n_in + (size_t)rows * width;
    float *base = state + HEADER_FLOATS;
    int chosen = -1, reuse = 0;
    for (int k = 0; k < h->stores && chosen < 0; k++)
        if (h->valid[k] && memcmp(in, base + k * size + row_in, (n_in - row_in) * sizeof(float)) == 0) chosen = k, reuse = 1;
    if (chosen < 0) {   /* the least recently used store */
        chosen = 0;
        for (int k = 1; k < h->stores; k++)
            if (!h->valid[k] || (h->valid[chosen] && h->stamp[k] < h->stamp[chosen])) chosen = k;
        h->start[chosen] = 0;
    } else {
        h->start[chosen] = (h->start[chosen] + 1) % rows;
        h->reused++;
    }
    *index = chosen;
    Store store = {base + chosen * size, base + chosen * size + n_in, h->start[chosen], reuse};
    return store;
}

/* a store given a copy of ``in`` (n_in floats): valid and the newest */
static void store_done(float *state, int index, Store store, const float *in, size_t n_in) {
    StoreHeader *h = (StoreHeader *)state;
    memcpy(store.input, in, n_in * sizeof(float));
    h->valid[index] = 1;
    h->stamp[index] = ++h->clock;
}

/* row ``r`` (0 = the oldest) of a ring of ``rows`` rows of ``width`` floats starting at ``start`` */
NK_INLINE float *ring_row(float *rows_base, int start, int rows, int r, size_t width) {
    int physical = start + r;
    return rows_base + (size_t)(physical >= rows ? physical - rows : physical) * width;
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

/* act then BatchNorm (scale, shift) on ``rows`` consecutive rows of C_pad */
static void activate_and_normalise(int act, int rows, int C_pad, const float *bn_scale, const float *bn_shift,
                                   float *y) {
    activate(act, y, rows * C_pad);
    for (int r = 0; r < rows; r++, y += C_pad)
        for (int c = 0; c < C_pad; c++) y[c] = y[c] * bn_scale[c] + bn_shift[c];
}

/* Conv1D (valid) -> activation -> BatchNorm (scale, shift) -> MaxPool(pool), (T, C) in and out;
 * scratch: the (T_conv, C_pad) normalised convolution before pooling, where ``state`` is NULL;
 * else the state (a stream's reuse, above) holds it */
static void conv_block(int T_in, int C_in, int C_out, int C_pad, int K, int pool, int act, const float *in,
                       const float *W, const float *b, const float *bn_scale, const float *bn_shift, float *out,
                       float *scratch, float *state) {
    int T_out = (T_in - K + 1) / pool, T_conv = T_out * pool, index = 0;
    size_t n_in = (size_t)T_in * C_in;
    Store store = {NULL, scratch, 0, 0};
    if (state) store = store_for(state, in, n_in, (size_t)C_in, T_conv, (size_t)C_pad, &index);
    if (store.reuse) {   /* the newest position: inputs T_conv - 1 .. T_conv + K - 2 */
        float *y = ring_row(store.rows, store.start, T_conv, T_conv - 1, (size_t)C_pad);
        matvec(W_F32, K * C_in, C_pad, W, in + (size_t)(T_conv - 1) * C_in, b, y);
        activate_and_normalise(act, 1, C_pad, bn_scale, bn_shift, y);
    } else {
        matmul(T_conv, W_F32, K * C_in, C_pad, W, in, (size_t)C_in, b, store.rows);
        activate_and_normalise(act, T_conv, C_pad, bn_scale, bn_shift, store.rows);
    }
    for (int p = 0; p < T_out; p++) {
        float *o = out + (size_t)p * C_out;
        memcpy(o, ring_row(store.rows, store.start, T_conv, p * pool, (size_t)C_pad), (size_t)C_out * sizeof(float));
        for (int q = 1; q < pool; q++) {
            const float *row = ring_row(store.rows, store.start, T_conv, p * pool + q, (size_t)C_pad);
            for (int c = 0; c < C_out; c++) o[c] = row[c] > o[c] || row[c] != row[c] ? row[c] : o[c];   /* NaN wins, as in torch */
        }
    }
    if (state) store_done(state, index, store, in, n_in);
}

/* LSTM(U), gates i, f, g, o each padded to Up; W: the packed input weights (C_in rows), then
 * the packed recurrent ones (Up rows); out (T, U); scratch: the input projections (T, 4 Up;
 * where ``state`` is not NULL, a stream's reuse above, it holds them), then h (Up), c (Up),
 * the gates (4 Up) */
/* the cell update of ``n`` units from their gates i, f, g, o in turn (n each) */
NK_NOINLINE static void lstm_cells(int n, const float *gates, float *c, float *h) {
#if NK_SIMD
    for (int u = 0; u < n; u += 8) {
        __m256 i = sigmoid8(_mm256_loadu_ps(gates + u)), f = sigmoid8(_mm256_loadu_ps(gates + n + u));
        __m256 g = tanh8(_mm256_loadu_ps(gates + 2 * n + u)), o = sigmoid8(_mm256_loadu_ps(gates + 3 * n + u));
        __m256 cell = _mm256_fmadd_ps(f, _mm256_loadu_ps(c + u), _mm256_mul_ps(i, g));
        _mm256_storeu_ps(c + u, cell);
        _mm256_storeu_ps(h + u, _mm256_mul_ps(o, tanh8(cell)));
    }
#else
    for (int u = 0; u < n; u++) {
        float i = act_scalar(ACT_SIGMOID, gates[u]), f = act_scalar(ACT_SIGMOID, gates[n + u]);
        float g = tanhf(gates[2 * n + u]), o = act_scalar(ACT_SIGMOID, gates[3 * n + u]);
        c[u] = f * c[u] + i * g;
        h[u] = o * tanhf(c[u]);
    }
#endif
}

/* The Dense layer an LSTM layer's flattened output feeds (OP_LSTM_DENSE): weights dW (float32 or
 * float16, as matvec's), bias db, output y (n_pad), activation act; the LSTM adds each step's
 * outputs to the sums right after the step, in the order of the flattened input (t U + u), so
 * every output is the same chain of FMAs as the Dense op's own pass, the same result to the bit,
 * and the weight stream overlaps the recurrence (whose steps wait on each other). */
typedef struct {
    int fmt, n_pad, act;
    const void *W;
    const float *b;
    float *y;
} FedDense;

static void lstm_layer(int T, int C_in, int U, int Up, const float *in, const float *W, const float *b,
                       float *out, float *scratch, float *state, const FedDense *dense) {
    int G = 4 * Up, index = 0;
    size_t n_in = (size_t)T * C_in;
    float *h = scratch + (size_t)T * G, *c = h + Up, *gates = c + Up;
    const float *recurrent = W + (size_t)C_in * G;
    Store store = {NULL, scratch, 0, 0};
    if (state) store = store_for(state, in, n_in, (size_t)C_in, T, (size_t)G, &index);
    if (store.reuse)   /* the newest step's projection */
        matvec(W_F32, C_in, G, W, in + (size_t)(T - 1) * C_in, b, ring_row(store.rows, store.start, T, T - 1, (size_t)G));
    else
        matmul(T, W_F32, C_in, G, W, in, (size_t)C_in, b, store.rows);
    if (state) store_done(state, index, store, in, n_in);
    memset(h, 0, (size_t)Up * sizeof(float));
    memset(c, 0, (size_t)Up * sizeof(float));
    for (int t = 0; t < T; t++) {
        const float *step = ring_row(store.rows, store.start, T, t, (size_t)G);
        matvec(W_F32, Up, G, recurrent, h, step, gates);
        lstm_cells(Up, gates, c, h);
        if (dense)
            matvec_rows(dense->fmt, T * U, t * U, U, dense->n_pad, dense->W, h, t ? dense->y : dense->b, dense->y);
        else
            memcpy(out + (size_t)t * U, h, (size_t)U * sizeof(float));
    }
    if (dense) activate(dense->act, dense->y, dense->n_pad);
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
            conv_block(a[1], a[2], a[3], a[4], a[5], a[6], a[7], q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7]);
            break;
        case OP_LSTM:
            lstm_layer(a[1], a[2], a[3], a[4], q[0], q[1], q[2], q[3], q[4], q[5], NULL);
            break;
        case OP_LSTM_DENSE: {   /* a[5] the Dense's n_pad, a[6] its activation, a[7] its format */
            FedDense dense = {a[7], a[5], a[6], q[5], q[6], q[7]};
            lstm_layer(a[1], a[2], a[3], a[4], q[0], q[1], q[2], NULL, q[3], q[4], &dense);
            break;
        }
        case OP_DENSE:   /* a[6] rows, a[7] floats apart at the input, a[3] at the output; q[5] int8's scratch */
            if (a[5] == W_I8) matmul_q(a[6], a[1], a[3], q[1], q[0], (size_t)a[7], q[2], q[3], q[4], q[5]);
            else matmul(a[6], a[5], a[1], a[3], q[1], q[0], (size_t)a[7], q[2], q[4]);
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
