/* compare.c - how two solutions of one scene differ: the norms of qmcrad
   diff, over the radiance L of (3.4) of every element and channel, relative
   to the second solution (the reference). Both must describe the same
   elements: the same count, each element's triangle, its area to 1e-8
   relative (a table's nine digits round it by up to 5e-9). */
#include <math.h>
#include <string.h>

#include "qr_internal.h"

int qr_solution_compare(const qr_Solution *a, const qr_Solution *b,
                        double sigma, qr_Difference *d, qr_Error *err)
{
    memset(d, 0, sizeof *d);
    d->have_se = a->replicas >= 2 || b->replicas >= 2;
    if (a->nelements != b->nelements)
        return qrU_error(err, QR_EINPUT, "the tables have %zu and %zu elements",
                         a->nelements, b->nelements);
    double sum = 0, ref = 0, sq = 0, refsq = 0;
    for (size_t k = 0; k < a->nelements; k++) {
        const qr_Element *x = &a->elements[k], *y = &b->elements[k];
        if (x->tri != y->tri ||
            !(fabs(x->area - y->area) <= 1e-8 * fmax(fabs(x->area), fabs(y->area))))
            return qrU_error(err, QR_EINPUT, "element %zu differs: triangle %d, "
                             "area %.9g against triangle %d, area %.9g", k,
                             (int)x->tri, x->area, (int)y->tri, y->area);
        for (int c = 0; c < 3; c++) {
            double diff = fabs(x->L[c] - y->L[c]);
            sum += x->area * diff;
            ref += x->area * fabs(y->L[c]);
            sq += x->area * diff * diff;
            refsq += x->area * y->L[c] * y->L[c];
            if (d->have_se) {
                double se = sqrt(x->se_L[c] * x->se_L[c] + y->se_L[c] * y->se_L[c]);
                double z = se > 0 ? diff / se : diff > 0 ? INFINITY : 0;
                d->beyond += z > sigma;
                if (z > d->worst_z) {
                    d->worst_z = z;
                    d->worst_z_element = k;
                    d->worst_z_channel = c;
                }
            }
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
    return QR_OK;
}
