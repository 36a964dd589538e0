/* compare.c - how two solutions of one scene differ: the norms of qmcrad
   diff, over the radiance L of (3.4) of every element and channel, relative
   to the second solution (the reference), and, where the tables carry error
   bars, a test with a stated false-alarm rate. Both must describe the same
   elements: the same count, each element's triangle, its area to 1e-8
   relative (a table's nine digits round it by up to 5e-9).

   The test (docs/NUMERICS.md, "Comparing two tables"). A replicated table's
   se_L is the standard error of a mean of R independent replicas, an
   estimate with R - 1 degrees of freedom, so t = (L_a - L_b) / sqrt(se_a^2
   + se_b^2) follows Student's t with the Welch-Satterthwaite degrees of
   freedom nu = (se_a^2 + se_b^2)^2 / (se_a^4 / (R_a - 1) + se_b^4 /
   (R_b - 1)), not the normal law (over 4464 values of two R = 16 tables:
   4 beyond 4, where a normal law expects 0.28 and t(30) 1.7). And a
   table is thousands of tests at once: the family is decided by Holm's
   weighted step-down, which keeps the chance that any true hypothesis is
   rejected at most alpha whatever their number or dependence. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

/* ---- Student's t ----------------------------------------------------------- */

/* The continued fraction of the incomplete beta I_x(a, b) (modified Lentz;
   it converges fast for x < (a + 1) / (a + b + 2)), times its prefactor
   x^a (1 - x)^b / (a B(a, b)); y = 1 - x, passed apart so that a small y
   keeps its digits. */
static double beta_fraction(double a, double b, double x, double y)
{
    const double tiny = 1e-300;
    double c = 1, d = 1 - (a + b) * x / (a + 1);
    if (fabs(d) < tiny) d = tiny;
    d = 1 / d;
    double f = d;
    for (int n = 2; n < 40000; n++) {
        /* d_2m = m (b - m) x / ((a + 2m - 1)(a + 2m)), d_2m+1 =
           -(a + m)(a + b + m) x / ((a + 2m)(a + 2m + 1)). */
        int m = n / 2;
        double num = n % 2 ? -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))
                           : m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m));
        d = 1 + num * d;
        c = 1 + num / c;
        if (fabs(d) < tiny) d = tiny;
        if (fabs(c) < tiny) c = tiny;
        d = 1 / d;
        f *= c * d;
        if (n % 2 && fabs(c * d - 1) < 1e-16) break;
    }
    return exp(a * log(x) + b * log(y) - log(a) -
               (lgamma(a) + lgamma(b) - lgamma(a + b))) * f;
}

double qr_student_p(double t, double nu)
{
    if (!(nu > 0) || isnan(t)) return NAN;
    t = fabs(t);
    if (t == 0) return 1;
    if (isinf(t)) return 0;
    if (nu > 1e7) return erfc(t / sqrt(2));  /* the normal law, to 1e-7 */
    /* p = I_x(nu/2, 1/2), x = nu / (nu + t^2); near x = 1 (small t) by the
       symmetry I_x(a, b) = 1 - I_{1-x}(b, a). */
    double s = nu + t * t, x = nu / s, y = t * t / s, a = nu / 2, b = 0.5;
    if (x < (a + 1) / (a + b + 2)) return beta_fraction(a, b, x, y);
    return 1 - beta_fraction(b, a, y, x);
}

/* ---- The comparison -------------------------------------------------------- */

/* One hypothesis of the family: its p-value and weight, and what it is. */
typedef struct Test {
    double p, w;
    size_t element;  /* SIZE_MAX: a total */
    int channel;
} Test;

static int by_ratio(const void *x, const void *y)
{
    const Test *a = x, *b = y;
    double ra = a->p / a->w, rb = b->p / b->w;
    return (ra > rb) - (ra < rb);
}

/* Welch-Satterthwaite's degrees of freedom of va + vb, variances estimated
   with ra - 1 and rb - 1 degrees of freedom (a side of one solve: no
   term). */
static double welch(double va, double ra, double vb, double rb)
{
    double den = (ra >= 2 ? va * va / (ra - 1) : 0) + (rb >= 2 ? vb * vb / (rb - 1) : 0);
    return den > 0 ? (va + vb) * (va + vb) / den : INFINITY;
}

/* Holm's weighted step-down over the n tests (sorted here): H_(k) is
   rejected while p_(k) <= alpha w_(k) / (the weights of those not yet
   rejected). The count rejected, and the smallest adjusted p-value. */
static size_t holm(Test *t, size_t n, double alpha, double *min_adjusted)
{
    double left = 0;
    for (size_t k = 0; k < n; k++) left += t[k].w;
    qsort(t, n, sizeof *t, by_ratio);
    *min_adjusted = n ? fmin(1, t[0].p / t[0].w * left) : 1;
    size_t k = 0;
    while (k < n && t[k].p <= alpha * t[k].w / left) left -= t[k++].w;
    return k;
}

/* The L1, RMS and largest relative norms into d. */
static void norms(const qr_Solution *a, const qr_Solution *b, qr_Difference *d)
{
    double sum = 0, ref = 0, sq = 0, refsq = 0;
    for (size_t k = 0; k < a->nelements; k++) {
        const qr_Element *x = &a->elements[k], *y = &b->elements[k];
        for (int c = 0; c < 3; c++) {
            double diff = fabs(x->L[c] - y->L[c]);
            sum += x->area * diff;
            ref += x->area * fabs(y->L[c]);
            sq += x->area * diff * diff;
            refsq += x->area * y->L[c] * y->L[c];
            if (y->L[c] == 0) {
                d->zero_mismatch += diff != 0;
            } else if (diff / fabs(y->L[c]) > d->max) {
                d->max = diff / fabs(y->L[c]);
                d->max_element = k;
                d->max_channel = c;
            }
        }
    }
    d->l1 = ref > 0 ? sum / ref : (sum > 0 ? INFINITY : 0);
    d->rms = refsq > 0 ? sqrt(sq / refsq) : (sq > 0 ? INFINITY : 0);
}

/* The variance a table's rounding adds to a value v it prints: %.9g is
   within 5e-9 |v| of it, an error taken as uniform (a tiny floor that
   keeps values computed exactly, as the closed furnace's totals are, from
   being called different by their last digit). */
static double rounding(double v)
{
    return 5e-9 * v * 5e-9 * v / 3;
}

/* The error every replica of a side shares, as a variance: the walks'
   survival is decided by the path's index, the same in every replica (the
   absorbing walk: i + 1/2 < N q_1 ... q_l), so each replica's estimate
   carries a deterministic error of about one path's share, reflected / N_r
   (N_r = N / R paths a replica), that their spread cannot show. Measured:
   the closed furnace's total at N_r = 2000 is 1.25e-4 low with an se of
   1e-16. Nothing for a side of one solve (its own error is not known). */
static double shared(const qr_Solution *s, double reflected)
{
    if (s->replicas < 2 || !s->paths) return 0;
    double per = reflected * (double)s->replicas / (double)s->paths;
    return per * per;
}

/* The area-weighted totals' tests into t (3 of them), where both tables
   say their total's se (a table of one solve: 0, exactly); 0 if not. */
static int totals(const qr_Solution *a, const qr_Solution *b, qr_Difference *d, Test *t)
{
    int ok = 1;
    for (int c = 0; c < 3; c++)
        ok &= (a->replicas < 2 || a->se_area_L[c] > 0) &&
              (b->replicas < 2 || b->se_area_L[c] > 0);
    if (!ok) return 0;
    double ta[3] = {0, 0, 0}, tb[3] = {0, 0, 0};  /* sum A L */
    double ra[3] = {0, 0, 0}, rb[3] = {0, 0, 0};  /* the rows' rounding */
    double fa[3] = {0, 0, 0}, fb[3] = {0, 0, 0};  /* reflected: sum A (L - Le) */
    for (size_t k = 0; k < a->nelements; k++)
        for (int c = 0; c < 3; c++) {
            const qr_Element *x = &a->elements[k], *y = &b->elements[k];
            ta[c] += x->area * x->L[c];
            tb[c] += y->area * y->L[c];
            ra[c] += 2 * rounding(x->area * x->L[c]);
            rb[c] += 2 * rounding(y->area * y->L[c]);
            fa[c] += x->area * (x->L[c] - x->le[c]);
            fb[c] += y->area * (y->L[c] - y->le[c]);
        }
    for (int c = 0; c < 3; c++) {
        double va = (a->replicas >= 2 ? a->se_area_L[c] * a->se_area_L[c] : 0) + ra[c] +
                    shared(a, fa[c]),
               vb = (b->replicas >= 2 ? b->se_area_L[c] * b->se_area_L[c] : 0) + rb[c] +
                    shared(b, fb[c]);
        d->total_t[c] = (ta[c] - tb[c]) / sqrt(va + vb);
        t[c] = (Test){qr_student_p(d->total_t[c], welch(va, a->replicas, vb, b->replicas)),
                      1.0 / 6, SIZE_MAX, c};
    }
    return 1;
}

/* Whether a replicated side's estimate of a value is near enough the
   normal law to be tested at Holm's thresholds (p near 10^-6): its
   effective number of hits ((L - Le) / se)^2, as a mean of n equal-weight
   hits has, at least QR_DIFF_MIN_HITS; a side of one solve always. */
static int enough_hits(int replicas, double L, double le, double se)
{
    if (replicas < 2) return 1;
    double n = (L - le) / se;
    return n * n >= QR_DIFF_MIN_HITS;
}

/* The per-value tests into t (d->tested of them), with the counts beyond
   sigma, 2, 3 and 4, and the expected counts. */
static void values(const qr_Solution *a, const qr_Solution *b, double sigma,
                   qr_Difference *d, Test *t)
{
    int ra = a->replicas, rb = b->replicas;
    d->dof_min = INFINITY;
    for (size_t k = 0; k < a->nelements; k++)
        for (int c = 0; c < 3; c++) {
            const qr_Element *x = &a->elements[k], *y = &b->elements[k];
            double diff = x->L[c] - y->L[c];
            double sa = x->se_L[c], sb = y->se_L[c];
            if ((ra >= 2 && !(sa > 0)) || (rb >= 2 && !(sb > 0))) {
                d->unhit += diff != 0;
                continue;
            }
            if (!enough_hits(ra, x->L[c], x->le[c], sa) ||
                !enough_hits(rb, y->L[c], y->le[c], sb)) {
                d->few++;
                continue;
            }
            double va = sa * sa + rounding(x->L[c]) + shared(a, x->L[c] - x->le[c]),
                   vb = sb * sb + rounding(y->L[c]) + shared(b, y->L[c] - y->le[c]);
            double nu = welch(va, ra, vb, rb), z = fabs(diff) / sqrt(va + vb);
            d->dof_min = fmin(d->dof_min, nu);
            d->dof_max = fmax(d->dof_max, nu);
            d->beyond += z > sigma;
            for (int j = 0; j < 3; j++) {
                d->observed[j] += z > j + 2;
                d->expected[j] += qr_student_p(j + 2, nu);
            }
            if (z > d->worst_z) {
                d->worst_z = z;
                d->worst_z_element = k;
                d->worst_z_channel = c;
            }
            t[d->tested++] = (Test){qr_student_p(z, nu), 1, k, c};
        }
}

int qr_solution_compare_at(const qr_Solution *a, const qr_Solution *b,
                           double sigma, double alpha, qr_Difference *d,
                           qr_Error *err)
{
    memset(d, 0, sizeof *d);
    d->alpha = alpha;
    d->min_adjusted = 1;
    d->have_se = a->replicas >= 2 || b->replicas >= 2;
    if (!(alpha > 0 && alpha < 1))
        return qrU_error(err, QR_EINPUT, "alpha must be in (0, 1), not %g", alpha);
    if (a->nelements != b->nelements)
        return qrU_error(err, QR_EINPUT, "the tables have %zu and %zu elements",
                         a->nelements, b->nelements);
    for (size_t k = 0; k < a->nelements; k++) {
        const qr_Element *x = &a->elements[k], *y = &b->elements[k];
        if (x->tri != y->tri ||
            !(fabs(x->area - y->area) <= 1e-8 * fmax(fabs(x->area), fabs(y->area))))
            return qrU_error(err, QR_EINPUT, "element %zu differs: triangle %d, "
                             "area %.9g against triangle %d, area %.9g", k,
                             (int)x->tri, x->area, (int)y->tri, y->area);
    }
    norms(a, b, d);
    if (!d->have_se) return QR_OK;
    Test *t = QR_MALLOC((3 * a->nelements + 3) * sizeof *t);
    if (!t) return qrU_error(err, QR_ENOMEM, "out of memory");
    values(a, b, sigma, d, t);
    /* Weights: the totals 1/6 each, the values the rest (all, without
       totals) in equal shares. */
    d->have_totals = totals(a, b, d, t + d->tested);
    size_t n = d->tested + (d->have_totals ? 3 : 0);
    for (size_t k = 0; k < d->tested; k++)
        t[k].w = (d->have_totals ? 0.5 : 1.0) / (double)d->tested;
    d->rejected = holm(t, n, alpha, &d->min_adjusted);
    if (n) {
        d->min_is_total = t[0].element == SIZE_MAX;
        d->min_element = d->min_is_total ? 0 : t[0].element;
        d->min_channel = t[0].channel;
    }
    d->differ = d->rejected > 0;
    QR_FREE(t);
    return QR_OK;
}

int qr_solution_compare(const qr_Solution *a, const qr_Solution *b,
                        double sigma, qr_Difference *d, qr_Error *err)
{
    return qr_solution_compare_at(a, b, sigma, 0.01, d, err);
}
