/* table.c - the element table (README, "The element table"): a header of
   "# key: value" lines, then one row per element with its area, Le, rho,
   the arriving power phi and the radiance L of (3.4), every number %.9g:
   nine significant digits, within 5e-9 of the double relatively.

   Written through util.c's atomic output, in the "C" locale whatever the
   host chose, so that the bytes depend on the solution alone. */
#include "qr_internal.h"

/* x, but 0 for -0: in round-to-nearest -0 + 0 is +0, and every other x
   is unchanged, so "-0" is never printed. */
static double unsigned_zero(double x)
{
    return x + 0.0;
}

/* Three values as " %.9g %.9g %.9g". */
static void put3(FILE *f, const double v[3])
{
    fprintf(f, " %.9g %.9g %.9g", unsigned_zero(v[0]), unsigned_zero(v[1]),
            unsigned_zero(v[2]));
}

int qr_solution_save(const qr_Solution *sol, const char *path, qr_Error *err)
{
    qrU_Out o;
    int rc = qrU_out_open(&o, path, err);
    if (rc) return rc;
    FILE *f = o.f;
    fprintf(f, "# qmcrad elements v1\n");
    fprintf(f, "# paths: %llu\n", (unsigned long long)sol->paths);
    fprintf(f, "# sequence: %s\n", qr_sequence_name(sol->sequence));
    if (sol->sequence == QR_SEQ_RANDOM || sol->sequence == QR_SEQ_HALTON_SCRAMBLED)
        fprintf(f, "# seed: %llu\n", (unsigned long long)sol->seed);
    fprintf(f, "# rho_bar: %.9g\n", sol->rho_bar);
    fprintf(f, "# rays: %llu\n", (unsigned long long)sol->rays);
    fprintf(f, "# trace_seconds: %.3f\n", sol->trace_seconds);
    fprintf(f, "# build_seconds: %.3f\n", sol->build_seconds);
    fprintf(f, "# threads: %d\n", sol->threads);
    fprintf(f, "# elements: %zu\n", sol->nelements);
    fprintf(f, "# untraced_paths: %llu\n", (unsigned long long)sol->untraced);
    fprintf(f, "# max_reflections: %d\n", sol->max_reflections);
    fprintf(f, "# emitted:");
    put3(f, sol->emitted);
    fprintf(f, "\n# escaped:");
    put3(f, sol->escaped);
    fputc('\n', f);
    fprintf(f, "# power_unit: %.9g\n", sol->unit);
    fprintf(f, "# index tri area Le_r Le_g Le_b rho_r rho_g rho_b "
               "phi_r phi_g phi_b L_r L_g L_b\n");
    for (size_t i = 0; i < sol->nelements; i++) {
        const qr_Element *e = &sol->elements[i];
        fprintf(f, "%zu %d %.9g", i, e->tri, unsigned_zero(e->area));
        put3(f, e->le);
        put3(f, e->rho);
        put3(f, e->phi);
        put3(f, e->L);
        fputc('\n', f);
    }
    return qrU_out_close(&o, err);
}
