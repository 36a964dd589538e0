/* qmcrad-mpi.c - the quasi-random walk on several processes (make mpi,
   Open MPI's mpicc; never part of the core). It runs qmcrad's own command
   line (main.c, qrC_main: the same options, checks and messages) on every
   rank. Each solve's paths are split into R contiguous blocks, one a rank
   (qr_Options.part, parts); each rank traces its own with its threads;
   the integer power sums are added by MPI_Allreduce (128-bit integers: the
   order does not matter), so that every rank holds the whole solution,
   the one-process table byte for byte but for the _seconds lines
   (docs/FORMATS.md, "Partials": the same sums a merge adds). Rank 0 alone
   checks and writes the outputs: the table, the picture or mesh, the
   partial, the particle cloud.

       mpirun -n R qmcrad-mpi [qmcrad's options] scene.obj

   Refused by name: --save-state, --resume and --preview-every (a rank
   keeps only its own part's stops and previews), and qmcrad's diff, merge
   and trace (one process each). */
#include <mpi.h>
#include <stdint.h>

#include "cli.h"
#include "qmcrad.h"

/* The reduction of 128-bit sums: inout += in, element by element (a
   commutative operation: integer sums in any order). */
static void add_sums(void *in, void *inout, int *len, MPI_Datatype *type)
{
    const qr_Sum *a = in;
    qr_Sum *b = inout;
    (void)type;
    for (int k = 0; k < *len; k++) {
        b[k].lo += a[k].lo;
        b[k].hi += a[k].hi + (b[k].lo < a[k].lo);
    }
}

/* qr_Options.combine: every rank's sums added into every rank's, the rays
   summed, the deepest path and the slowest rank's tracing time taken. */
static int combine(void *ud, qr_Solution *sol)
{
    (void)ud;
    size_t count = 3 * (sol->nelements + 2 + (size_t)sol->nlevels);
    if (count > INT32_MAX) return -1;
    MPI_Datatype sum_type;
    MPI_Op sum_op;
    MPI_Type_contiguous(2, MPI_UINT64_T, &sum_type);
    MPI_Type_commit(&sum_type);
    MPI_Op_create(add_sums, 1, &sum_op);
    unsigned long long rays = sol->rays;
    int ok = MPI_Allreduce(MPI_IN_PLACE, sol->sums, (int)count, sum_type, sum_op,
                           MPI_COMM_WORLD) == MPI_SUCCESS &&
             MPI_Allreduce(MPI_IN_PLACE, &rays, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM,
                           MPI_COMM_WORLD) == MPI_SUCCESS &&
             MPI_Allreduce(MPI_IN_PLACE, &sol->max_reflections, 1, MPI_INT, MPI_MAX,
                           MPI_COMM_WORLD) == MPI_SUCCESS &&
             MPI_Allreduce(MPI_IN_PLACE, &sol->trace_seconds, 1, MPI_DOUBLE, MPI_MAX,
                           MPI_COMM_WORLD) == MPI_SUCCESS;
    sol->rays = rays;
    MPI_Op_free(&sum_op);
    MPI_Type_free(&sum_type);
    return ok ? 0 : -1;
}

/* The largest status of all ranks'. */
static int agree(void *ud, int rc)
{
    int all = rc;
    (void)ud;
    MPI_Allreduce(&rc, &all, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    return all;
}

int main(int argc, char **argv)
{
    qrC_Ranks ranks = {0, 1, agree, combine, NULL};
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &ranks.rank);
    MPI_Comm_size(MPI_COMM_WORLD, &ranks.size);
    int rc = qrC_main(argc, argv, &ranks);
    MPI_Finalize();
    return rc;
}
