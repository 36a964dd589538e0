/* qmcrad-mpi.c - the quasi-random walk on several processes (make mpi,
   Open MPI's mpicc; never part of the core): the ranks split the paths
   0 .. N-1 into R contiguous blocks, each traces its own with its threads
   (qr_Options.shard_begin, shard_end), the integer power sums are added
   by MPI_Reduce (128-bit integers: the order does not matter), and rank 0 writes
   the table, the one-process table byte for byte but for the _seconds
   lines (docs/FORMATS.md, "Partials": the same sums a merge adds).

       mpirun -n R qmcrad-mpi [-n N] [--seq S] [--seed S] [--walk W]
              [--no-specular] [--subdiv K] [-j T] --elements FILE scene.obj */
#include <mpi.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qmcrad.h"

static int usage(int rank)
{
    if (rank == 0)
        fprintf(stderr, "usage: mpirun -n R qmcrad-mpi [-n N] [--seq S] [--seed S] "
                        "[--walk W] [--no-specular] [--subdiv K] [-j T] --elements "
                        "FILE scene.obj\n");
    return 2;
}

/* The options; 0, or 2 for a usage error. */
static int parse(int argc, char **argv, qr_Options *opt, const char **elements,
                 const char **scene)
{
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--no-specular")) opt->no_specular = 1;
        else if (!v && a[0] == '-') return 2;
        else if (!strcmp(a, "-n")) opt->paths = (uint64_t)strtod(argv[++i], NULL);
        else if (!strcmp(a, "--seq")) { if (qr_sequence_parse(argv[++i], &opt->sequence)) return 2; }
        else if (!strcmp(a, "--seed")) opt->seed = strtoull(argv[++i], NULL, 10);
        else if (!strcmp(a, "--walk")) { if (qr_walk_parse(argv[++i], &opt->walk)) return 2; }
        else if (!strcmp(a, "--subdiv")) opt->subdiv = atoi(argv[++i]);
        else if (!strcmp(a, "-j")) opt->threads = atoi(argv[++i]);
        else if (!strcmp(a, "--elements")) *elements = argv[++i];
        else if (a[0] == '-' || *scene) return 2;
        else *scene = a;
    }
    return *scene && *elements ? 0 : 2;
}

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

int main(int argc, char **argv)
{
    int rank, size;
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &size);
    qr_Options opt = qr_options_default();
    const char *elements = NULL, *scene_file = NULL;
    if (parse(argc, argv, &opt, &elements, &scene_file)) {
        MPI_Finalize();
        return usage(rank);
    }
    qr_Scene *scene = NULL;
    qr_Solution *sol = NULL;
    qr_Error err;
    /* Rank r traces the paths r N / R .. (r + 1) N / R - 1. */
    opt.shard_begin = opt.paths / (uint64_t)size * (uint64_t)rank +
                      opt.paths % (uint64_t)size * (uint64_t)rank / (uint64_t)size;
    opt.shard_end = rank + 1 == size ? opt.paths
                  : opt.paths / (uint64_t)size * (uint64_t)(rank + 1) +
                    opt.paths % (uint64_t)size * (uint64_t)(rank + 1) / (uint64_t)size;
    int ok = opt.paths >= (uint64_t)size &&
             qr_scene_load(&scene, scene_file, &err) == QR_OK &&
             qr_solve(&sol, scene, &opt, &err) == QR_OK;
    if (!ok)
        fprintf(stderr, "qmcrad-mpi, rank %d: %s\n", rank,
                opt.paths < (uint64_t)size ? "fewer paths than ranks" : err.message);
    int all = 0;
    MPI_Allreduce(&ok, &all, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
    if (!all) {
        qr_solution_free(sol);
        qr_scene_free(scene);
        MPI_Finalize();
        return 1;
    }
    /* The sums (128-bit: added by add_sums, carrying from the low half),
       the rays, the deepest path and the tracing time. */
    int count = (int)(3 * (sol->nelements + 2 + (size_t)sol->nlevels));
    MPI_Datatype sum_type;
    MPI_Op sum_op;
    MPI_Type_contiguous(2, MPI_UINT64_T, &sum_type);
    MPI_Type_commit(&sum_type);
    MPI_Op_create(add_sums, 1, &sum_op);
    qr_Sum *sums = rank == 0 ? malloc((size_t)count * sizeof *sums) : NULL;
    unsigned long long rays = sol->rays, total_rays = 0;
    int deepest = sol->max_reflections, max_deepest = 0;
    double secs = sol->trace_seconds, max_secs = 0;
    MPI_Reduce(sol->sums, sums, count, sum_type, sum_op, 0, MPI_COMM_WORLD);
    MPI_Reduce(&rays, &total_rays, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    MPI_Reduce(&deepest, &max_deepest, 1, MPI_INT, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Reduce(&secs, &max_secs, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD);
    MPI_Op_free(&sum_op);
    MPI_Type_free(&sum_type);
    int rc = 0;
    if (rank == 0) {
        memcpy(sol->sums, sums, (size_t)count * sizeof *sums);
        sol->rays = total_rays;
        sol->max_reflections = max_deepest;
        sol->trace_seconds = max_secs;
        sol->shard_begin = 0;
        sol->shard_end = opt.paths;
        qr_solution_resum(sol);
        if (qr_solution_save(sol, elements, &err) != QR_OK) {
            fprintf(stderr, "qmcrad-mpi: %s\n", err.message);
            rc = 1;
        } else {
            fprintf(stderr, "qmcrad-mpi: %d ranks, %llu paths, %llu rays, %.2f s "
                            "tracing (the slowest rank): wrote %s\n", size,
                    (unsigned long long)opt.paths, total_rays, max_secs, elements);
        }
        free(sums);
    }
    qr_solution_free(sol);
    qr_scene_free(scene);
    MPI_Finalize();
    return rc;
}
