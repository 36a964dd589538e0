/* study.c - error norms and slopes of the convergence study (study.h). */
#include <math.h>
#include <stdlib.h>

#include "study.h"

const char *const study_norm_names[NORMS] = {"mean", "wmean", "rms", "wrms",
                                             "max"};

static double scalar(const qr_Element *e)
{
    return (e->L[0] + e->L[1] + e->L[2]) / 3;  /* s(L), the channel mean */
}

int study_ref_init(StudyRef *ref, const qr_Solution *sol)
{
    ref->n = sol->nelements;
    ref->value = calloc(ref->n + 1, sizeof *ref->value);
    ref->area = calloc(ref->n + 1, sizeof *ref->area);
    ref->wmean = 0;
    if (!ref->value || !ref->area) {
        study_ref_free(ref);
        return -1;
    }
    for (size_t k = 0; k < ref->n; k++) ref->area[k] = sol->elements[k].area;
    return 0;
}

void study_ref_add(StudyRef *ref, const qr_Solution *sol, double weight)
{
    for (size_t k = 0; k < ref->n; k++)
        ref->value[k] += weight * scalar(&sol->elements[k]);
}

void study_ref_finish(StudyRef *ref)
{
    double a = 0, m = 0;
    for (size_t k = 0; k < ref->n; k++) {
        a += ref->area[k];
        m += ref->area[k] * ref->value[k];
    }
    ref->wmean = m / a;
}

void study_ref_free(StudyRef *ref)
{
    free(ref->value);
    free(ref->area);
    ref->value = ref->area = NULL;
}

void study_norms(const StudyRef *ref, const qr_Solution *sol,
                 double norms[NORMS])
{
    double sum = 0, msum = 0, wsum = 0, mwsum = 0, sq = 0, wsq = 0, mx = 0,
           a = 0;
    for (size_t k = 0; k < ref->n; k++) {
        double l = scalar(&sol->elements[k]), m = ref->value[k],
               w = ref->area[k], d = l - m;
        sum += l;
        msum += m;
        wsum += w * l;
        mwsum += w * m;
        sq += d * d;
        wsq += w * d * d;
        mx = fmax(mx, fabs(d));
        a += w;
    }
    double n = (double)ref->n;
    norms[NORM_MEAN] = fabs(sum / n - msum / n) / ref->wmean;
    norms[NORM_WMEAN] = fabs(wsum / a - mwsum / a) / ref->wmean;
    norms[NORM_RMS] = sqrt(sq / n) / ref->wmean;
    norms[NORM_WRMS] = sqrt(wsq / a) / ref->wmean;
    norms[NORM_MAX] = mx / ref->wmean;
}

double study_slope(const double *n, const double *err, int count)
{
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int m = 0;
    for (int k = 0; k < count; k++) {
        if (!(err[k] > 0)) continue;  /* log of 0: an exact hit, left out */
        double x = log10(n[k]), y = log10(err[k]);
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
        m++;
    }
    double den = m * sxx - sx * sx;
    return m >= 2 && den != 0 ? (m * sxy - sx * sy) / den : NAN;
}

void study_sizes(double lo, double hi, int count, uint64_t *n)
{
    for (int k = 0; k < count; k++)
        n[k] = (uint64_t)llround(pow(10, lo + (hi - lo) * k / (count - 1)));
}
