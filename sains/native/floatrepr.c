/* Rows of doubles as CSV lines of their Python reprs, in C.
 *
 * The reference is Python's own repr of a float (orchestrator.stream.csv_bytes without the kernel):
 * the shortest decimal that reads back to the same double, the one nearest to it when several are
 * that short (the even last digit on a tie), laid out as CPython's float_repr lays it out:
 *
 *   0.0, -0.0, inf, -inf, nan (no sign);
 *   digits d1..dn with the point after decpt of them (x = 0.d1..dn 10^decpt):
 *     decpt <= -4 or decpt > 16:  d1[.d2..dn]e[+-]XX (at least two exponent digits);
 *     decpt <= 0:                 0.00..0d1..dn;
 *     0 < decpt < n:              d1..d_decpt.d_decpt+1..dn;
 *     decpt >= n:                 d1..dn00..0.0
 *
 * The digits are those of Schubfach (R. Giulietti, "The Schubfach way to render doubles", 2020): the
 * bounds of the double's rounding interval, scaled by a power of ten (pow10_table.h, 128-bit
 * overestimates) and rounded to odd, tell which decimal of the coarser grid (one digit fewer) or of the
 * finer one lies inside, exactly, in 64-bit integers.  tests/test_native.py checks every layout rule
 * and millions of doubles (random bit patterns, every power of two and its neighbours, powers of ten,
 * integers, subnormals) against repr.
 */

#include <stdint.h>
#include <string.h>

#include "pow10_table.h"

/* floor(x / 2^n) of a signed x, without shifting a negative number */
static int32_t floor_shift(int32_t x, int n) { return x >= 0 ? x >> n : ~(~x >> n); }

/* the top 64 bits of the 192-bit g cp (g = {hi, lo}), rounded to odd: their lowest bit set when the
 * bits below are not zero (one unit of the middle word being the overestimate's slack) */
static uint64_t round_to_odd(const uint64_t g[2], uint64_t cp)
{
#if defined(__SIZEOF_INT128__)
    unsigned __int128 x = (unsigned __int128)cp * g[1];
    unsigned __int128 y = (unsigned __int128)cp * g[0] + (uint64_t)(x >> 64);
    uint64_t y1 = (uint64_t)(y >> 64), y0 = (uint64_t)y;
#else
    /* 64 x 64 -> 128 in 32-bit halves */
    uint64_t a = cp, parts[2][2];
    for (int w = 0; w < 2; w++) {
        uint64_t b = g[w], al = a & 0xffffffffu, ah = a >> 32, bl = b & 0xffffffffu, bh = b >> 32;
        uint64_t ll = al * bl, lh = al * bh, hl = ah * bl, hh = ah * bh;
        uint64_t mid = hl + (ll >> 32), mid2 = lh + (mid & 0xffffffffu);
        parts[w][0] = hh + (mid >> 32) + (mid2 >> 32);
        parts[w][1] = (ll & 0xffffffffu) | (mid2 << 32);
    }
    uint64_t y0 = parts[0][1] + parts[1][0];
    uint64_t y1 = parts[0][0] + (y0 < parts[1][0]);
#endif
    return y1 | (y0 > 1);
}

/* the shortest decimal dig 10^e of the positive finite double with exponent field be and fraction bf;
 * dig may end in zeros */
static void shortest(uint64_t bf, uint32_t be, uint64_t *dig, int32_t *e)
{
    uint64_t c;
    int32_t q;
    if (be != 0) {
        c = bf | ((uint64_t)1 << 52);
        q = (int32_t)be - 1075;
        if (q <= 0 && q > -53 && (c & (((uint64_t)1 << -q) - 1)) == 0) { /* an integer below 2^53 */
            *dig = c >> -q;
            *e = 0;
            return;
        }
    } else {
        c = bf;
        q = -1074;
    }
    int even = (c & 1) == 0;
    int lower_closer = bf == 0 && be > 1; /* the double below is half as far as the one above */
    uint64_t cbl = 4 * c - 2 + (uint64_t)lower_closer, cb = 4 * c, cbr = 4 * c + 2;
    /* k = floor(log10 2^q), or floor(log10 (3/4) 2^q) when the lower bound is closer */
    int32_t k = floor_shift(q * 1262611 - (lower_closer ? 524031 : 0), 22);
    int32_t h = q + floor_shift(-k * 1741647, 19) + 1; /* q + floor(log2 10^-k) + 1, in 1..4 */
    const uint64_t *g = POW10[-k - POW10_K_MIN];
    uint64_t vbl = round_to_odd(g, cbl << h), vb = round_to_odd(g, cb << h), vbr = round_to_odd(g, cbr << h);
    uint64_t lower = vbl + !even, upper = vbr - !even;
    uint64_t s = vb >> 2;
    if (s >= 10) { /* one digit fewer: at most one decimal of that grid is inside */
        uint64_t sp = s / 10;
        int up_in = lower <= 40 * sp, wp_in = 40 * sp + 40 <= upper;
        if (up_in != wp_in) {
            *dig = sp + wp_in;
            *e = k + 1;
            return;
        }
    }
    int u_in = lower <= 4 * s, w_in = 4 * s + 4 <= upper;
    if (u_in != w_in) {
        *dig = s + w_in;
        *e = k;
        return;
    }
    uint64_t mid = 4 * s + 2; /* both inside: the nearer, the even one on a tie */
    *dig = s + (vb > mid || (vb == mid && (s & 1) != 0));
    *e = k;
}

/* the repr of x into out (at most 24 bytes); returns the length */
static int repr_double(double x, char *out)
{
    uint64_t bits;
    memcpy(&bits, &x, 8);
    uint64_t bf = bits & (((uint64_t)1 << 52) - 1);
    uint32_t be = (uint32_t)(bits >> 52) & 0x7ffu;
    char *p = out;
    if (be == 0x7ffu) {
        if (bf != 0) {
            memcpy(p, "nan", 3);
            return 3;
        }
        if (bits >> 63)
            *p++ = '-';
        memcpy(p, "inf", 3);
        return (int)(p - out) + 3;
    }
    if (bits >> 63)
        *p++ = '-';
    if (be == 0 && bf == 0) {
        memcpy(p, "0.0", 3);
        return (int)(p - out) + 3;
    }
    uint64_t dig;
    int32_t e;
    shortest(bf, be, &dig, &e);
    while (dig % 10 == 0) {
        dig /= 10;
        e++;
    }
    char d[20];
    int n = 0;
    for (uint64_t v = dig; v; v /= 10)
        d[19 - n++] = (char)('0' + v % 10);
    const char *ds = d + 20 - n;
    int decpt = n + e;
    if (decpt <= -4 || decpt > 16) {
        *p++ = ds[0];
        if (n > 1) {
            *p++ = '.';
            memcpy(p, ds + 1, (size_t)(n - 1));
            p += n - 1;
        }
        int x10 = decpt - 1;
        *p++ = 'e';
        *p++ = x10 < 0 ? '-' : '+';
        if (x10 < 0)
            x10 = -x10;
        if (x10 >= 100)
            *p++ = (char)('0' + x10 / 100);
        *p++ = (char)('0' + x10 / 10 % 10);
        *p++ = (char)('0' + x10 % 10);
    } else if (decpt <= 0) {
        *p++ = '0';
        *p++ = '.';
        memset(p, '0', (size_t)-decpt);
        p += -decpt;
        memcpy(p, ds, (size_t)n);
        p += n;
    } else if (decpt < n) {
        memcpy(p, ds, (size_t)decpt);
        p += decpt;
        *p++ = '.';
        memcpy(p, ds + decpt, (size_t)(n - decpt));
        p += n - decpt;
    } else {
        memcpy(p, ds, (size_t)n);
        p += n;
        memset(p, '0', (size_t)(decpt - n));
        p += decpt - n;
        *p++ = '.';
        *p++ = '0';
    }
    return (int)(p - out);
}

/* the most bytes a value takes (-2.2250738585072014e-308) */
int sains_repr_max(void) { return 24; }

/* n_rows rows of n_cols doubles (row-major) as CSV lines: the reprs joined by sep, each line ended by the
 * end_len bytes of end, into out (cap bytes).  Returns the bytes written, or -1 (nothing usable) when cap
 * is short of n_rows (n_cols (sains_repr_max() + 1) + end_len). */
long sains_csv_rows(long n_rows, long n_cols, const double *data, char sep, const char *end, int end_len, char *out,
                    long cap)
{
    if (n_rows < 0 || n_cols < 0 || end_len < 0 || cap < n_rows * (n_cols * 25 + end_len))
        return -1;
    char *p = out;
    for (long i = 0; i < n_rows; i++) {
        const double *row = data + i * n_cols;
        for (long j = 0; j < n_cols; j++) {
            if (j)
                *p++ = sep;
            p += repr_double(row[j], p);
        }
        memcpy(p, end, (size_t)end_len);
        p += end_len;
    }
    return (long)(p - out);
}
