/* decimal.c - decimal numbers, read and written exactly as the C library
   would, without it where a short exact computation decides: the loader's
   numbers (strtod's bits, qrU_decimal) and the table's (printf's "%.9g"
   bytes, qrU_g9).

   Both answer only where they can prove the answer and hand the rest to
   the C library, so their results are the library's by construction; the
   tests compare them with it on millions of numbers (docs/TESTING.md). */
/* pthread_once: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

#include "qr_internal.h"

/* ---- Reading ---------------------------------------------------------------- */

static int eisel_lemire(uint64_t m, int k, double *v);

int qrU_decimal(const char *s, double *x)
{
    /* Clinger's fast path: at most 15 significant digits m (below 2^53,
       exact in a double) and a power of ten 10^k with |k| <= 22 (exact
       too), so that m * 10^k or m / 10^-k is one correctly rounded
       operation: strtod's result, bit for bit. Up to 19 digits, or a
       power beyond: eisel_lemire. */
    static const double ten[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                   1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                   1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
    const char *p = s;
    int neg = *p == '-', digits = 0, any = 0, point = 0, after = 0;
    if (*p == '-' || *p == '+') p++;
    uint64_t m = 0;
    for (;; p++) {
        if (*p >= '0' && *p <= '9') {
            any = 1;
            if (m == 0 && *p == '0') {  /* a leading zero: not significant */
                after += point;
                continue;
            }
            if (++digits > 19) return -1;  /* m < 10^19 < 2^64 */
            m = 10 * m + (uint64_t)(*p - '0');
            after += point;
        } else if (*p == '.' && !point) {
            point = 1;
        } else {
            break;
        }
    }
    if (!any) return -1;
    int e = 0;
    if (*p == 'e' || *p == 'E') {
        int eneg = *++p == '-', edigits = 0;
        if (*p == '-' || *p == '+') p++;
        for (; *p >= '0' && *p <= '9'; p++)
            if (++edigits > 4) return -1;  /* far outside the fast path anyway */
            else e = 10 * e + (*p - '0');
        if (!edigits) return -1;
        if (eneg) e = -e;
    }
    if (*p) return -1;
    int k = e - after;
    double v;
    if (m == 0) v = 0;
    else if (digits <= 15 && k >= -22 && k <= 22) v = k >= 0 ? (double)m * ten[k] : (double)m / ten[-k];
    else if (eisel_lemire(m, k, &v)) return -1;
    *x = neg ? -v : v;
    return 0;
}

/* ---- Powers of ten ---------------------------------------------------------- */

/* 10^p for P_MIN <= p <= P_MAX as c 2^f, c the 64-bit integer with its top
   bit set that is 10^p 2^-f truncated: 10^p = c 2^f (1 + d), 0 <= d < 2^-63.
   Made once, by exact integer arithmetic on numbers of up to 1200 bits
   (32-bit limbs), since a table of 650 constants would be harder to check
   than the 40 lines that make it. */
#define P_MIN (-310)
#define P_MAX 340
#define LIMBS 40  /* 10^340 < 2^1130 < 2^(32 LIMBS) */

static uint64_t pow_c[P_MAX - P_MIN + 1];
static int pow_f[P_MAX - P_MIN + 1];
static pthread_once_t pow_once = PTHREAD_ONCE_INIT;

typedef struct Big {
    uint32_t d[LIMBS];  /* the lowest limb first */
} Big;

static int big_bits(const Big *b)
{
    for (int k = LIMBS - 1; k >= 0; k--)
        if (b->d[k])
            for (int bit = 31; bit >= 0; bit--)
                if (b->d[k] >> bit & 1) return 32 * k + bit + 1;
    return 0;
}

static int big_bit(const Big *b, int i)
{
    return (int)(b->d[i / 32] >> (i % 32) & 1);
}

/* b's bits from bit i up, i.e. floor(b / 2^i), where that is below 2^64. */
static uint64_t big_top(const Big *b, int i)
{
    uint64_t c = 0;
    for (int k = 63; k >= 0; k--) c = c << 1 | (uint64_t)(i + k >= 0 ? big_bit(b, i + k) : 0);
    return c;
}

static void big_times10(Big *b)
{
    uint64_t carry = 0;
    for (int k = 0; k < LIMBS; k++) {
        uint64_t x = (uint64_t)b->d[k] * 10 + carry;
        b->d[k] = (uint32_t)x;
        carry = x >> 32;
    }
}

/* r >= b */
static int big_ge(const Big *r, const Big *b)
{
    for (int k = LIMBS - 1; k >= 0; k--)
        if (r->d[k] != b->d[k]) return r->d[k] > b->d[k];
    return 1;
}

static void big_sub(Big *r, const Big *b)
{
    uint64_t borrow = 0;
    for (int k = 0; k < LIMBS; k++) {
        uint64_t x = (uint64_t)r->d[k] - b->d[k] - borrow;
        r->d[k] = (uint32_t)x;
        borrow = x >> 63;
    }
}

static void big_twice(Big *r)
{
    for (int k = LIMBS - 1; k > 0; k--) r->d[k] = r->d[k] << 1 | r->d[k - 1] >> 31;
    r->d[0] <<= 1;
}

static void make_powers(void)
{
    Big t;  /* 10^p */
    memset(&t, 0, sizeof t);
    t.d[0] = 1;
    for (int p = 0; p <= P_MAX; p++, big_times10(&t)) {
        int B = big_bits(&t);  /* 2^(B-1) <= 10^p < 2^B */
        pow_c[p - P_MIN] = big_top(&t, B - 64);
        pow_f[p - P_MIN] = B - 64;
        if (p == 0 || -p < P_MIN) continue;
        /* 10^-p: c = floor(2^(63+B) / 10^p), in [2^63, 2^64) as 10^p is not
           a power of two; bit by bit, the remainder r starting at 2^(B-1). */
        Big r;
        memset(&r, 0, sizeof r);
        r.d[(B - 1) / 32] = 1u << ((B - 1) % 32);
        uint64_t c = 0;
        for (int k = 0; k < 64; k++) {
            big_twice(&r);
            int bit = big_ge(&r, &t);
            if (bit) big_sub(&r, &t);
            c = c << 1 | (uint64_t)bit;
        }
        pow_c[-p - P_MIN] = c;
        pow_f[-p - P_MIN] = -(63 + B);
    }
}

/* a b as hi 2^64 + lo, exactly, in 32-bit pieces. */
static void mul64(uint64_t a, uint64_t b, uint64_t *hi, uint64_t *lo)
{
    uint64_t a0 = a & 0xffffffffu, a1 = a >> 32, b0 = b & 0xffffffffu, b1 = b >> 32;
    uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
    uint64_t mid = (p00 >> 32) + (p01 & 0xffffffffu) + (p10 & 0xffffffffu);
    *lo = (mid << 32) | (p00 & 0xffffffffu);
    *hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
}

/* m 10^k correctly rounded (to nearest, ties to even) into *v, m > 0,
   where one 64 x 64-bit product decides it (Eisel and Lemire's way, with
   a 64-bit power): 0, or -1 for strtod (a possible tie or carry, a power
   outside the table, a result that is not a normal double).

   M = m 2^z has its top bit set, 10^k = c 2^f (1 + d) with 0 <= d < 2^-63,
   so m 10^k = T 2^(f - z) with T in [P, P + M), P = M c: the error is
   below 2^64, in P's low word, and moves P's high word hi by at most one.
   The 53 bits of the result and the rounding bit are the top 54 of hi;
   the sh bits below them decide, unless they are all ones (a carry could
   reach the rounding bit) or, with the rounding bit set, all zero (T
   could be exactly half way). */
static int eisel_lemire(uint64_t m, int k, double *v)
{
    if (k < P_MIN || k > P_MAX) return -1;
    pthread_once(&pow_once, make_powers);
    int z = 0;
    while (!(m >> 63)) {
        m <<= 1;
        z++;
    }
    uint64_t hi, lo;
    mul64(m, pow_c[k - P_MIN], &hi, &lo);
    int sh = hi >> 63 ? 10 : 9;
    uint64_t low = hi & ((1ull << sh) - 1), top = hi >> sh;  /* top: 54 bits */
    if (low == (1ull << sh) - 1 || ((top & 1) && low == 0)) return -1;
    uint64_t mant = (top >> 1) + (top & 1);  /* up, if the rounding bit is set */
    int e2 = 64 + sh + 1 + pow_f[k - P_MIN] - z;
    if (mant >> 53) {  /* rounded up to 2^53 */
        mant >>= 1;
        e2++;
    }
    if (e2 < -1074 || e2 > 971) return -1;  /* not normal, or not finite */
    *v = ldexp((double)mant, e2);
    return 0;
}

/* ---- Writing ---------------------------------------------------------------- */

/* The nine significant digits of |x| = M 2^e (M with its top bit set) at
   the decimal exponent *E: D = round(|x| 10^(8 - E)) in [10^8, 10^9),
   rounded to nearest. 0 and D, or 1: *E is off by one (D outside that
   range; *E moved), or -1: |x| 10^(8-E) lies too near a tie to decide. */
static int nine_digits(uint64_t M, int e, int *E, uint64_t *D)
{
    int p = 8 - *E;
    uint64_t hi, lo;
    mul64(M, pow_c[p - P_MIN], &hi, &lo);
    /* V = |x| 10^p = hi:lo 2^(e + f) (1 + d): the integer part I above bit
       s = -(e + f) of hi:lo, the fraction below it, and V less than 2^-33
       above what they say (V < 10^9 < 2^30, d < 2^-63). hi:lo >= 2^126 and
       V < 10^10 put s between 94 and 128; t = s - 64 fraction bits in hi. */
    int s = -(e + pow_f[p - P_MIN]), t = s - 64;
    uint64_t I = t < 64 ? hi >> t : 0;
    if (I >= 1000000000u) {
        ++*E;
        return 1;
    }
    if (I < 100000000u) {
        --*E;
        return 1;
    }
    /* The fraction's top t bits (lo adds less than one of their units),
       against one half; tol of their units is at least 2^-31 of V's. */
    uint64_t frac = hi & ((1ull << t) - 1), half = 1ull << (t - 1);
    uint64_t tol = t > 31 ? 1ull << (t - 31) : 1;
    if (frac + 1 + tol <= half) *D = I;
    else if (frac >= half + tol) *D = I + 1;  /* V > I + 1/2 */
    else return -1;
    if (*D == 1000000000u) {  /* 999999999.5 and up: 10^8 at E + 1 */
        *D = 100000000u;
        ++*E;
    }
    return 0;
}

int qrU_g9(double x, char *out)
{
    if (x == 0) return (int)strlen(strcpy(out, signbit(x) ? "-0" : "0"));
    if (!isfinite(x)) return snprintf(out, 32, "%.9g", x);
    pthread_once(&pow_once, make_powers);
    int e2;
    double m = frexp(fabs(x), &e2);  /* |x| = m 2^e2, 1/2 <= m < 1 */
    uint64_t M = (uint64_t)ldexp(m, 64);  /* exact: 53 bits moved up */
    int e = e2 - 64;
    /* floor(log10 |x|) is floor((e2 - 1) log10 2) or one more. */
    int E = (int)floor((e2 - 1) * 0.30102999566398120), rc = 1;
    uint64_t D = 0;
    for (int k = 0; k < 3 && rc == 1; k++) rc = nine_digits(M, e, &E, &D);
    if (rc) return snprintf(out, 32, "%.9g", x);  /* a tie, or 10^8 or 10^9 exactly */
    char dig[9];
    for (int k = 8; k >= 0; k--, D /= 10) dig[k] = (char)('0' + D % 10);
    int nd = 9;  /* %g drops the trailing zeros (and then a bare point) */
    while (nd > 1 && dig[nd - 1] == '0') nd--;
    char *o = out;
    if (x < 0) *o++ = '-';
    if (E < -4 || E >= 9) {  /* %e: d.ddde+XX */
        *o++ = dig[0];
        if (nd > 1) {
            *o++ = '.';
            memcpy(o, dig + 1, (size_t)nd - 1);
            o += nd - 1;
        }
        *o++ = 'e';
        *o++ = E < 0 ? '-' : '+';
        int a = E < 0 ? -E : E;
        if (a >= 100) *o++ = (char)('0' + a / 100);
        *o++ = (char)('0' + a / 10 % 10);
        *o++ = (char)('0' + a % 10);
    } else if (E >= 0) {  /* %f: E + 1 digits, a point, the rest */
        memcpy(o, dig, (size_t)E + 1);
        o += E + 1;
        if (nd > E + 1) {
            *o++ = '.';
            memcpy(o, dig + E + 1, (size_t)(nd - E - 1));
            o += nd - E - 1;
        }
    } else {  /* 0.000ddd */
        *o++ = '0';
        *o++ = '.';
        for (int k = 0; k < -E - 1; k++) *o++ = '0';
        memcpy(o, dig, (size_t)nd);
        o += nd;
    }
    *o = 0;
    return (int)(o - out);
}
