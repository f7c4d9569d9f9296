/* A plain hand-written AVX2 SAD block matcher: the speed reference for slam-disparity's raw path.
 *
 * Winner-take-all over disparities 0..ndisp-1 (ndisp a multiple of 16, at most 256) with a
 * win x win window (odd, at most 15 so that window sums fit u16), no prefilter, no validation,
 * integer disparities, one thread. The classic incremental scheme: per-column sums of the
 * absolute differences over the window's rows, updated by the entering and leaving row; window
 * sums slid along the row by the entering and leaving column; 16 disparities per 256-bit vector.
 * Pixels whose window or disparity range leaves the image get -1. Ties go to the smaller
 * disparity. Built by benches/sad_reference.py with `cc -O3 -mavx2 -shared -fPIC`.
 */
#include <immintrin.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_VECS 16

/* |a - b| of 16 bytes, widened to 16 u16 lanes. */
static inline __m256i absdiff16(__m128i a, __m128i b) {
    __m128i d = _mm_or_si128(_mm_subs_epu8(a, b), _mm_subs_epu8(b, a));
    return _mm256_cvtepu8_epi16(d);
}

/* rev[j] = right[w - 1 - j] for j < w, 0 beyond: right[x - d] for d = d0..d0+15 is then the
 * 16 bytes at rev + (w - 1 - x + d0). */
static void reverse_row(const uint8_t *right, int w, int pad, uint8_t *rev) {
    for (int j = 0; j < w; j++) rev[j] = right[w - 1 - j];
    memset(rev + w, 0, (size_t)pad);
}

/* col[x * ndisp + d] += sign * |left[x] - right[x - d]| for every x and d. */
static void add_row(const uint8_t *left, const uint8_t *rev, int w, int nv, uint16_t *col, int subtract) {
    for (int x = 0; x < w; x++) {
        __m128i l = _mm_set1_epi8((char)left[x]);
        const uint8_t *r = rev + (w - 1 - x);
        uint16_t *c = col + (size_t)x * nv * 16;
        for (int v = 0; v < nv; v++) {
            __m256i ad = absdiff16(l, _mm_loadu_si128((const __m128i *)(r + 16 * v)));
            __m256i s = _mm256_load_si256((const __m256i *)(c + 16 * v));
            s = subtract ? _mm256_sub_epi16(s, ad) : _mm256_add_epi16(s, ad);
            _mm256_store_si256((__m256i *)(c + 16 * v), s);
        }
    }
}

/* Returns 0 on success, -1 on bad arguments or allocation failure. */
int sad_avx2(const uint8_t *left, const uint8_t *right, int w, int h, int ndisp, int win, int16_t *disp) {
    if (ndisp <= 0 || ndisp % 16 || ndisp > 16 * MAX_VECS || win < 1 || win % 2 == 0 || win > 15 || w < 1 || h < 1)
        return -1;
    const int r = win / 2, nv = ndisp / 16;
    const size_t col_bytes = (size_t)w * ndisp * sizeof(uint16_t);
    uint16_t *col = aligned_alloc(32, (col_bytes + 31) / 32 * 32);
    uint8_t *rev_in = malloc((size_t)w + ndisp + 16);
    uint8_t *rev_out = malloc((size_t)w + ndisp + 16);
    if (!col || !rev_in || !rev_out) {
        free(col); free(rev_in); free(rev_out);
        return -1;
    }
    for (size_t i = 0; i < (size_t)w * h; i++) disp[i] = -1;
    memset(col, 0, col_bytes);
    const int x_lo = ndisp - 1 + r, x_hi = w - r; /* outputs in [x_lo, x_hi) */
    if (h >= win && x_lo < x_hi) {
        for (int y = 0; y < win; y++) {
            reverse_row(right + (size_t)y * w, w, ndisp + 16, rev_in);
            add_row(left + (size_t)y * w, rev_in, w, nv, col, 0);
        }
        for (int y = r; y < h - r; y++) {
            if (y > r) { /* slide the column sums down one row */
                int yin = y + r, yout = y - r - 1;
                reverse_row(right + (size_t)yin * w, w, ndisp + 16, rev_in);
                reverse_row(right + (size_t)yout * w, w, ndisp + 16, rev_out);
                add_row(left + (size_t)yin * w, rev_in, w, nv, col, 0);
                add_row(left + (size_t)yout * w, rev_out, w, nv, col, 1);
            }
            __m256i ws[MAX_VECS];
            for (int v = 0; v < nv; v++) ws[v] = _mm256_setzero_si256();
            for (int x = x_lo - r; x <= x_lo + r; x++)
                for (int v = 0; v < nv; v++)
                    ws[v] = _mm256_add_epi16(ws[v], _mm256_load_si256((const __m256i *)(col + ((size_t)x * nv + v) * 16)));
            int16_t *out = disp + (size_t)y * w;
            for (int x = x_lo; x < x_hi; x++) {
                __m256i m = ws[0];
                for (int v = 1; v < nv; v++) m = _mm256_min_epu16(m, ws[v]);
                __m128i m8 = _mm_min_epu16(_mm256_castsi256_si128(m), _mm256_extracti128_si256(m, 1));
                __m256i best = _mm256_set1_epi16((short)_mm_cvtsi128_si32(_mm_minpos_epu16(m8)));
                int d = 0;
                for (int v = 0; v < nv; v++) {
                    unsigned mask = (unsigned)_mm256_movemask_epi8(_mm256_cmpeq_epi16(ws[v], best));
                    if (mask) { d = 16 * v + __builtin_ctz(mask) / 2; break; }
                }
                out[x] = (int16_t)d;
                if (x + 1 < x_hi) {
                    const uint16_t *cin = col + (size_t)(x + r + 1) * nv * 16, *cout = col + (size_t)(x - r) * nv * 16;
                    for (int v = 0; v < nv; v++)
                        ws[v] = _mm256_sub_epi16(_mm256_add_epi16(ws[v], _mm256_load_si256((const __m256i *)(cin + 16 * v))),
                                                 _mm256_load_si256((const __m256i *)(cout + 16 * v)));
                }
            }
        }
    }
    free(col); free(rev_in); free(rev_out);
    return 0;
}
