/* qmcrad.c - qr_solve: the quasi-random walk of [Kel96] 3.1 run over all
   N paths on several threads, and the element rows it gives. walk.c traces
   the paths; this file cuts 0 .. N-1 into blocks for the workers, sums
   their tallies, and turns the sums into the solution's elements: Phi_k,
   and L_k of (3.4) (ALGORITHM.md section 1). With previews it traces from
   path N-1 down, as the paper's figure 5 does.

   Invariant: the solution is the same bits for any number of threads.
   Path i is a pure function of (scene, N, i) (walk.c), and the powers are
   sums of integers (qrW_Tally), which do not depend on the order of the
   additions.

   References (resolved here once for the whole tree)
   [Kel96]  A. Keller, Quasi-Monte Carlo Radiosity, Rendering Techniques '96
            (Proc. 7th Eurographics Workshop on Rendering), Springer, 1996.
   [HW64]   J. H. Halton, G. B. Smith, Algorithm 247: Radical-inverse
            quasi-random point sequence, CACM 7(12):701-702, 1964 (the key
            is [Kel96]'s, which names the authors Halton and Weller).
   [Fau92]  H. Faure, Good permutations for extreme discrepancy, Journal of
            Number Theory 42(1):47-56, 1992 (halton.c).
   [Owe95]  A. B. Owen, Randomly permuted (t,m,s)-nets and (t,s)-sequences,
            in Monte Carlo and Quasi-Monte Carlo Methods in Scientific
            Computing, Springer Lecture Notes in Statistics 106, 1995
            (halton.c).
   [SWZ96]  P. Shirley, C. Wang, K. Zimmerman, Monte Carlo techniques for
            direct lighting calculations, ACM TOG 15(1), 1996 (walk.c).
   [Duff17] T. Duff et al., Building an orthonormal basis, revisited, JCGT
            6(1), 2017 (walk.c).
   [CA74]   H.-C. Chen, Y. Asau, On generating random variates from an
            empirical distribution, AIIE Transactions 6(2), 1974 (walk.c).
   [WBW13]  S. Woop, C. Benthin, I. Wald, Watertight ray/triangle
            intersection, JCGT 2(1), 2013 (bvh.c).
   [Ize13]  T. Ize, Robust BVH ray traversal, JCGT 2(2), 2013 (bvh.c).
   [Wal07]  I. Wald, On fast construction of SAH-based bounding volume
            hierarchies, IEEE RT 2007 (bvh.c).
   [LW94]   E. P. Lafortune, Y. D. Willems, Using the modified Phong
            reflectance model for physically based rendering, report
            CW 197, KU Leuven, 1994 (walk.c: the glossy lobe). */
/* sysconf: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <pthread.h>
#include <string.h>
#include <unistd.h>

#include "qr_internal.h"

#define PI 3.14159265358979323846
#define BLOCK 4096  /* paths a worker takes at a time */
#define MAX_THREADS 64

/* Paths a .. b-1 cut into blocks of BLOCK, handed to the workers in turn. */
typedef struct Job {
    const qrW_Walk *w;
    uint64_t a, b, next;
    uint64_t *done, total;   /* for progress reports */
    int stop;                /* the progress callback asked to stop */
    pthread_mutex_t lock;
} Job;

/* A worker writes its tally and its Halton cursor on every ray: each one
   starts a cache line of its own (aligned, sizeof a multiple of 64), so
   that two threads never write into the same line. */
typedef struct Worker {
    _Alignas(64) Job *job;
    qrW_Tally tally;
    qrH_Vector h;
    double *v;
} Worker;

static void *worker_run(void *arg)
{
    Worker *wk = arg;
    Job *job = wk->job;
    const qrW_Walk *w = job->w;
    for (;;) {
        pthread_mutex_lock(&job->lock);
        uint64_t lo = job->next;
        uint64_t hi = job->b - lo > BLOCK ? lo + BLOCK : job->b;
        job->next = hi;
        int stop = job->stop;
        pthread_mutex_unlock(&job->lock);
        if (lo >= job->b || stop) return NULL;
        for (int r = 0; r < w->nranges; r++) {
            uint64_t b = w->ranges[r].begin > lo ? w->ranges[r].begin : lo;
            uint64_t e = w->ranges[r].end < hi ? w->ranges[r].end : hi;
            if (b < e)
                qrW_trace_range(w, &wk->tally, &wk->h, wk->v, b, e,
                                w->ranges[r].reflections);
        }
        pthread_mutex_lock(&job->lock);
        *job->done += hi - lo;
        if (w->opt->progress &&
            w->opt->progress(w->opt->progress_ud, *job->done, job->total))
            job->stop = 1;
        pthread_mutex_unlock(&job->lock);
    }
}

/* Traces paths a .. b-1 on the workers and adds their tallies to sum.
   Returns non-zero if the progress callback stopped it. */
static int trace_interval(const qrW_Walk *w, Worker *wk, int nthreads, qrW_Tally *sum,
                          uint64_t a, uint64_t b, uint64_t *done,
                          uint64_t total)
{
    Job job = {w, a, b, a, done, total, 0, PTHREAD_MUTEX_INITIALIZER};
    pthread_t tid[MAX_THREADS];
    int started = 0;
    for (int k = 0; k < nthreads; k++) wk[k].job = &job;
    for (int k = 1; k < nthreads; k++)
        if (pthread_create(&tid[k], NULL, worker_run, &wk[k]) == 0) started = k;
        else break;
    worker_run(&wk[0]);  /* if a thread could not start, the others cover */
    for (int k = 1; k <= started; k++) pthread_join(tid[k], NULL);
    pthread_mutex_destroy(&job.lock);
    for (int k = 0; k < nthreads; k++) qrW_tally_move(w, sum, &wk[k].tally);
    return job.stop;
}

/* ---- Results ------------------------------------------------------------------ */

/* (3.4) L = Le + rho E / pi with E = Phi / |A|, channel c of element e. */
static double radiance(const qr_Element *e, int c)
{
    return e->le[c] + (e->area > 0 ? e->rho[c] * e->phi[c] / (PI * e->area) : 0);
}

/* The paper's walk at N paths: per depth l the share lost[l] of the power
   reflected there that no later path stands for. M_l = floor(N rho_bar^l)
   paths make a hit at depth l and reflect rho w from it; the M_{l+1} that
   go on stand for it with rho w / rho_bar, for the share M_{l+1} / (rho_bar
   M_l) of it. The rest is the truncated power: all of it after the
   deepest level (M = 0 there), a sliver (either sign: the floors round
   both ways) before. Returns the depths, or -1 (out of memory). */
static int lost_shares(uint64_t n, double rho_bar, double lost[QRW_LEVELS])
{
    qr_Range *r = QR_MALLOC(QRW_LEVELS * sizeof *r);
    uint64_t untraced;
    if (!r) return -1;
    int depths = qr_schedule(n, rho_bar, r, QRW_LEVELS, &untraced);
    for (int l = 0; l < depths; l++) {
        double here = (double)r[l].end, next = l + 1 < depths ? (double)r[l + 1].end : 0;
        lost[l] = rho_bar > 0 ? 1 - next / (rho_bar * here) : 0;
    }
    QR_FREE(r);
    return depths < 0 ? 0 : depths;
}

/* The power of a sum: sum 2^sum_exp / divisor (N, or the paths a preview
   has traced: N - N'), the 1/N of w_0 = P_k / (p_k N) that the walk
   leaves out (walk.c). */
static double power_of(double sum, int sum_exp, double divisor)
{
    return ldexp(sum / divisor, sum_exp);
}

/* phi, L, escaped and truncated of sol from the sums: per element phi,
   then escaped, truncated and the paper's per-depth sums level (nlevels
   of them), divided by divisor. The one computation for a solve, its
   previews, a merge, an MPI reduction and a continuation. */
static void rows_from(qr_Solution *sol, const qr_Sum (*phi)[3], const qr_Sum *escaped,
                      const qr_Sum *truncated, const qr_Sum (*level)[3], int nlevels,
                      double divisor)
{
    for (size_t e = 0; e < sol->nelements; e++) {
        qr_Element *el = &sol->elements[e];
        for (int c = 0; c < 3; c++) {
            el->phi[c] = power_of(qrU_sum_double(phi[e][c]), sol->sum_exp, divisor);
            el->L[c] = radiance(el, c);
        }
    }
    double lost[QRW_LEVELS];
    int depths = nlevels > 0 ? lost_shares(sol->paths, sol->rho_bar, lost) : 0;
    for (int c = 0; c < 3; c++) {
        double t = qrU_sum_double(truncated[c]);
        for (int l = 0; l < depths && l < nlevels; l++)
            t += lost[l] * qrU_sum_double(level[l][c]);
        sol->escaped[c] = power_of(qrU_sum_double(escaped[c]), sol->sum_exp, divisor);
        sol->truncated[c] = power_of(t, sol->sum_exp, divisor);
    }
}

/* The element rows from the sums, divided by divisor (N; previews: the
   paths traced). */
static void solution_fill(qr_Solution *sol, const qrW_Walk *w, const qrW_Tally *sum,
                          double divisor)
{
    const qr_Scene *s = w->scene;
    memset(sol->emitted, 0, sizeof sol->emitted);
    for (size_t t = 0; t < s->ntriangles; t++) {
        const qr_Material *m = &s->materials[s->triangles[t].material];
        size_t K = w->face[t].ksub, first = w->face[t].first;
        for (size_t e = first; e < first + K * K; e++) {
            qr_Element *el = &sol->elements[e];
            el->tri = (int32_t)t;
            el->material = s->triangles[t].material;
            qrE_corners(s, (int32_t)t, (uint32_t)K, e - first, el->p);
            el->area = w->area[t] / ((double)K * K);  /* congruent cells */
            for (int c = 0; c < 3; c++) {
                /* A textured element's means over it (walk.c). */
                el->le[c] = w->el_le ? w->el_le[e][c] : m->ke[c];
                el->rho[c] = w->el_rho ? w->el_rho[e][c] : m->kd[c];
            }
        }
        for (int c = 0; c < 3; c++) {
            double le = m->ke[c];
            if (w->el_le) {  /* the mean over the triangle of its elements' */
                le = 0;
                for (size_t e = first; e < first + K * K; e++) le += w->el_le[e][c];
                le /= (double)K * K;
            }
            sol->emitted[c] += PI * w->area[t] * le;
        }
    }
    rows_from(sol, (const qr_Sum(*)[3])sum->phi, sum->escaped, sum->truncated,
              (const qr_Sum(*)[3])sum->level, sum->level ? QRW_LEVELS : 0, divisor);
    sol->rays = sum->rays;
    if (w->absorb) sol->max_reflections = sum->deepest;
}

void qr_solution_resum(qr_Solution *sol)
{
    if (!sol->sums) return;
    size_t n = sol->nelements;
    rows_from(sol, (const qr_Sum(*)[3])sol->sums, sol->sums[n], sol->sums[n + 1],
              (const qr_Sum(*)[3])sol->sums + n + 2, sol->nlevels, (double)sol->paths);
}

static int online_cpus(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > MAX_THREADS ? MAX_THREADS : (int)n;
}

static void workers_free(Worker *wk, int n)
{
    for (int k = 0; wk && k < n; k++) {
        qrW_tally_free(&wk[k].tally);
        QR_FREE(wk[k].v);
        qrH_free(&wk[k].h);
    }
    qrU_aligned_free(wk);
}
/* Every number of the solution finite: QR_OK, or QR_EINPUT naming the
   first element whose radiance a double cannot hold (Le or Phi / A too
   large). */
static int check_finite(const qr_Solution *sol, const qr_Scene *s,
                        qr_Error *err)
{
    for (size_t e = 0; e < sol->nelements; e++)
        for (int c = 0; c < 3; c++)
            if (!isfinite(sol->elements[e].L[c]) ||
                !isfinite(sol->elements[e].phi[c]))
                return qrU_error(err, QR_EINPUT, "%s: element %zu: its "
                                 "radiance is beyond a double's range (Ke too "
                                 "large for its area)", s->name, e);
    for (int c = 0; c < 3; c++)
        if (!isfinite(sol->emitted[c]) || !isfinite(sol->escaped[c]))
            return qrU_error(err, QR_EINPUT, "%s: the emitted power is beyond "
                             "a double's range", s->name);
    return QR_OK;
}

static int check_options(const qr_Scene *s, const qr_Options *opt,
                         qr_Error *err)
{
    if (opt->paths < 1 || opt->paths > QR_MAX_PATHS)
        return qrU_error(err, QR_EINPUT, "paths must be 1 .. 2^36, not %llu",
                         (unsigned long long)opt->paths);
    if (opt->shard_end > opt->paths || opt->shard_begin > opt->shard_end ||
        (opt->shard_begin > 0 && opt->shard_end == 0))
        return qrU_error(err, QR_EINPUT, "the shard %llu .. %llu is not inside "
                         "0 .. %llu", (unsigned long long)opt->shard_begin,
                         (unsigned long long)opt->shard_end,
                         (unsigned long long)opt->paths);
    if (!qr_sequence_name(opt->sequence))
        return qrU_error(err, QR_EINPUT, "unknown sequence %d", (int)opt->sequence);
    if (!qr_walk_name(opt->walk))
        return qrU_error(err, QR_EINPUT, "unknown walk %d", (int)opt->walk);
    if (opt->replicas < 0 || opt->replicas > 1024 ||
        (uint64_t)opt->replicas > opt->paths)
        return qrU_error(err, QR_EINPUT, "replicas must be 1 .. 1024 and at "
                         "most the paths, not %d", opt->replicas);
    if (opt->replicas >= 2 && !qr_sequence_seeded(opt->sequence))
        return qrU_error(err, QR_EINPUT, "replicas need a randomized sequence "
                         "(halton-scrambled, halton-owen or random), not %s",
                         qr_sequence_name(opt->sequence));
    if (opt->replicas >= 2 && (opt->shard_end || opt->preview_every))
        return qrU_error(err, QR_EINPUT, "replicas do not go with shards or "
                         "previews");
    if (opt->subdiv < 1 || opt->subdiv > 4096 || !(opt->max_edge >= 0) ||
        opt->threads < 0 || opt->threads > MAX_THREADS)
        return qrU_error(err, QR_EINPUT, "%s: subdiv must be 1 .. 4096, "
                         "max_edge >= 0, threads 0 .. 64", s->name);
    return QR_OK;
}

/* The solution, its element rows, the summed tally and one worker per
   thread, each with its own tally, Halton vector and values. */
static int solve_alloc(qr_Solution **sol, Worker **wk, qrW_Tally *sum,
                       const qrW_Walk *w, int nthreads)
{
    size_t ne = w->nelements + 1;
    *sol = qrU_calloc(1, sizeof **sol);
    *wk = qrU_aligned_alloc(_Alignof(Worker), (size_t)nthreads * sizeof **wk);
    if (*wk) memset(*wk, 0, (size_t)nthreads * sizeof **wk);
    if (!*sol || !*wk || qrW_tally_init(w, sum)) return QR_ENOMEM;
    for (int k = 0; k < nthreads; k++) {
        Worker *x = &(*wk)[k];
        x->v = QR_MALLOC((size_t)w->dims * sizeof *x->v);  /* stepped only */
        if (qrW_tally_init(w, &x->tally) || !x->v ||
            qrH_init(&x->h, &w->halton, w->dims))
            return QR_ENOMEM;
    }
    (*sol)->elements = qrU_calloc(ne, sizeof *(*sol)->elements);
    return (*sol)->elements ? QR_OK : QR_ENOMEM;
}

/* What the solution says of the run, before any path is traced. */
static void solution_header(qr_Solution *sol, const qrW_Walk *w, int nthreads)
{
    const qr_Options *opt = w->opt;
    sol->nelements = w->nelements;
    sol->sequence = opt->sequence;
    sol->seed = opt->seed;
    sol->paths = opt->paths;
    sol->untraced = w->untraced;
    sol->max_reflections = w->absorb || w->nranges == 0 ? 0 : w->nranges - 1;
    sol->threads = nthreads;
    sol->rho_bar = w->rho_bar;
    sol->specular = w->spec != NULL;
    sol->walk = opt->walk;
    sol->growth = w->growth;
    sol->sum_exp = ilogb(w->unit) + w->ke_exp;  /* the unit is 2^e */
    sol->unit = ldexp(1.0 / (double)opt->paths, sol->sum_exp);
    sol->nlevels = w->absorb ? 0 : QRW_LEVELS;
    sol->build_seconds = w->build_seconds;
}

/* Traces the paths lo .. hi-1 into sum: all at once, or for previews from
   hi - 1 down, each preview_every paths a preview with the traced fraction
   scaled up by N / (N - N') (figure 5). *done counts the paths traced.
   QR_OK, or QR_ESTOPPED if a callback asked to stop. */
static int solve_loop(qr_Solution *sol, const qrW_Walk *w, Worker *wk,
                      int nthreads, qrW_Tally *sum, uint64_t lo, uint64_t hi,
                      uint64_t *done)
{
    const qr_Options *opt = w->opt;
    uint64_t n = opt->paths;
    double t0 = qrU_seconds();
    if (opt->preview_every == 0)
        return trace_interval(w, wk, nthreads, sum, lo, hi, done, hi - lo)
                   ? QR_ESTOPPED : QR_OK;
    for (uint64_t b = hi; b > lo;) {
        uint64_t a = b - lo > opt->preview_every ? b - opt->preview_every : lo;
        if (trace_interval(w, wk, nthreads, sum, a, b, done, hi - lo))
            return QR_ESTOPPED;
        b = a;
        if (opt->preview) {
            solution_fill(sol, w, sum, (double)(n - a));
            sol->trace_seconds = qrU_seconds() - t0;
            if (opt->preview(opt->preview_ud, sol, a) != 0) return QR_ESTOPPED;
        }
    }
    return QR_OK;
}

/* ---- Public --------------------------------------------------------------- */

qr_Options qr_options_default(void)
{
    qr_Options o;
    memset(&o, 0, sizeof o);
    o.paths = 1000000;
    o.sequence = QR_SEQ_HALTON_SCRAMBLED;  /* seed 0; the departure of qmcrad.h */
    o.subdiv = 1;
    return o;
}

/* A hash of what the walk's sums depend on: the scene (its geometry,
   materials, texture coordinates and texels) and the options that change
   the paths (the sequence and seed, the walk, specular, the elements);
   not N, which a continuation changes (a partial names it besides). */
static uint64_t scene_hash(const qr_Scene *s, const qr_Options *opt)
{
    uint64_t h[9] = {
        qrU_hash(s->vertices, s->nvertices * sizeof *s->vertices),
        qrU_hash(s->triangles, s->ntriangles * sizeof *s->triangles), 0,
        s->tri_uv ? qrU_hash(s->tri_uv, s->ntriangles * sizeof *s->tri_uv) : 0,
        qrU_hash(s->texcoords, s->ntexcoords * sizeof *s->texcoords), 0, 0, 0, 0};
    for (size_t m = 0; m < s->nmaterials; m++) {
        const qr_Material *mt = &s->materials[m];
        double v[12] = {mt->kd[0], mt->kd[1], mt->kd[2], mt->ke[0], mt->ke[1], mt->ke[2],
                        mt->ks[0], mt->ks[1], mt->ks[2], mt->ns, mt->illum,
                        (double)mt->kd_map.texture * 1024 + mt->ke_map.texture};
        h[2] = h[2] * 31 + qrU_hash(v, sizeof v);
    }
    for (size_t t = 0; t < s->ntextures; t++)
        h[5] = h[5] * 31 + qrU_hash(s->textures[t].level[0], 3 * sizeof(float) *
                                    (size_t)s->textures[t].width * (size_t)s->textures[t].height);
    double o[8] = {0, opt->sequence, (double)opt->seed, opt->walk,
                   opt->no_specular, opt->subdiv, opt->max_edge, 0};
    h[6] = qrU_hash(o, sizeof o);
    return qrU_hash(h, sizeof h);
}

/* The integer sums into sol (qr_partial_save): per element, then escaped
   and truncated; the paths lo .. hi-1 they are of. */
static int keep_sums(qr_Solution *sol, const qrW_Walk *w, const qr_Scene *s,
                     const qrW_Tally *sum, uint64_t lo, uint64_t hi)
{
    size_t n = w->nelements;
    sol->sums = QR_MALLOC((n + 2 + (size_t)sol->nlevels) * sizeof *sol->sums);
    if (!sol->sums) return QR_ENOMEM;
    memcpy(sol->sums, sum->phi, n * sizeof *sol->sums);
    memcpy(sol->sums[n], sum->escaped, sizeof sum->escaped);
    memcpy(sol->sums[n + 1], sum->truncated, sizeof sum->truncated);
    if (sol->nlevels)
        memcpy(sol->sums + n + 2, sum->level, (size_t)sol->nlevels * sizeof *sol->sums);
    sol->shard_begin = lo;
    sol->shard_end = hi;
    sol->scene_hash = scene_hash(s, w->opt);
    if (lo < hi) {
        if (!(sol->done = QR_MALLOC(sizeof *sol->done))) return QR_ENOMEM;
        sol->done[0][0] = lo;
        sol->done[0][1] = hi;
        sol->ndone = 1;
    }
    return QR_OK;
}

/* One solve of all opt->paths paths (qr_solve without replicas). */
static int solve_one(qr_Solution **out, const qr_Scene *s, const qr_Options *opt,
                     qr_Error *err)
{
    qrW_Walk w;
    qrW_Tally sum = {0};
    Worker *wk = NULL;
    qr_Solution *sol = NULL;
    int rc, nthreads = opt->threads > 0 ? opt->threads : online_cpus();
    *out = NULL;
    if ((rc = qrW_init(&w, s, opt, err)) != QR_OK) return rc;
    if ((rc = solve_alloc(&sol, &wk, &sum, &w, nthreads)) != QR_OK) {
        rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
        goto done;
    }
    solution_header(sol, &w, nthreads);

    uint64_t lo = opt->shard_begin, hi = opt->shard_end ? opt->shard_end
                                                          : opt->paths;
    uint64_t done = 0;
    double t0 = qrU_seconds();
    rc = solve_loop(sol, &w, wk, nthreads, &sum, lo, hi, &done);
    if (rc == QR_ESTOPPED) {
        rc = qrU_error(err, QR_ESTOPPED, "%s: stopped after %llu of %llu paths "
                       "(%.1f%%)", s->name, (unsigned long long)done,
                       (unsigned long long)(hi - lo),
                       100.0 * (double)done / (double)(hi - lo));
        goto done;
    }
    sol->trace_seconds = qrU_seconds() - t0;
    solution_fill(sol, &w, &sum, (double)opt->paths);
    if ((rc = keep_sums(sol, &w, s, &sum, lo, hi)) != QR_OK) {
        rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
        goto done;
    }
    if ((rc = check_finite(sol, s, err)) != QR_OK) goto done;
    *out = sol;
    sol = NULL;
done:
    qr_solution_free(sol);
    workers_free(wk, nthreads);
    qrW_tally_free(&sum);
    qrW_free(&w);
    return rc;
}

/* ---- Replicas: error bars ------------------------------------------------- */

/* Progress over all replicas: the paths of the replicas before this one
   added to the current one's. */
typedef struct Overall {
    const qr_Options *opt;
    uint64_t before;
} Overall;

static int overall_progress(void *ud, uint64_t done, uint64_t total)
{
    const Overall *o = ud;
    (void)total;
    return o->opt->progress(o->opt->progress_ud, o->before + done,
                            o->opt->paths);
}

/* R solves of N_r = floor(N / R) paths, one more for the first N mod R,
   with the seeds seed .. seed + R - 1. The solution is their mean weighted
   by N_r / N (so it is a solution of N paths); se_L is the standard error
   of that mean, sqrt(sum_r (L_r - mean_r L_r)^2 / (R (R - 1))), the
   replicas taken as equal (their N_r differ by one path at most). */
static int solve_replicas(qr_Solution **out, const qr_Scene *s,
                          const qr_Options *opt, qr_Error *err)
{
    int R = opt->replicas, rc = QR_OK;
    uint64_t n = opt->paths;
    qr_Solution *sum = NULL;
    double (*mean)[3] = NULL, (*m2)[3] = NULL;
    Overall overall = {opt, 0};
    for (int r = 0; r < R && rc == QR_OK; r++) {
        qr_Options o = *opt;
        qr_Solution *one;
        o.paths = n / (uint64_t)R + ((uint64_t)r < n % (uint64_t)R);
        o.seed = opt->seed + (uint64_t)r;
        o.replicas = 1;
        if (opt->progress) {
            o.progress = overall_progress;
            o.progress_ud = &overall;
        }
        if ((rc = solve_one(&one, s, &o, err)) != QR_OK) break;
        overall.before += o.paths;
        double w = (double)o.paths / (double)n;
        if (!sum) {
            sum = one;
            QR_FREE(sum->sums);  /* a mean of replicas has no sums */
            sum->sums = NULL;
            mean = qrU_calloc(one->nelements + 1, sizeof *mean);
            m2 = qrU_calloc(one->nelements + 1, sizeof *m2);
            if (!mean || !m2) {
                qr_solution_free(one);
                rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
                break;
            }
            for (int c = 0; c < 3; c++) {
                sum->escaped[c] *= w;
                sum->truncated[c] *= w;
            }
        } else {
            sum->rays += one->rays;
            sum->untraced += one->untraced;
            sum->build_seconds += one->build_seconds;
            sum->trace_seconds += one->trace_seconds;
            if (one->max_reflections > sum->max_reflections)
                sum->max_reflections = one->max_reflections;
            for (int c = 0; c < 3; c++) {
                sum->escaped[c] += w * one->escaped[c];
                sum->truncated[c] += w * one->truncated[c];
            }
        }
        for (size_t e = 0; e < one->nelements; e++)
            for (int c = 0; c < 3; c++) {
                qr_Element *x = &sum->elements[e];
                double L = one->elements[e].L[c];
                double delta = L - mean[e][c];  /* Welford, unweighted */
                mean[e][c] += delta / (r + 1);
                m2[e][c] += delta * (L - mean[e][c]);
                if (one != sum) x->phi[c] += w * one->elements[e].phi[c];
                else x->phi[c] *= w;
            }
        if (one != sum) qr_solution_free(one);
    }
    if (rc == QR_OK) {
        for (size_t e = 0; e < sum->nelements; e++)
            for (int c = 0; c < 3; c++) {
                qr_Element *x = &sum->elements[e];
                x->L[c] = radiance(x, c);  /* on the mean phi */
                x->se_L[c] = sqrt(m2[e][c] / ((double)R * (R - 1)));
            }
        sum->paths = n;
        sum->seed = opt->seed;
        sum->replicas = R;
        *out = sum;
        sum = NULL;
    }
    qr_solution_free(sum);
    QR_FREE(mean);
    QR_FREE(m2);
    return rc;
}

int qr_solve(qr_Solution **out, const qr_Scene *s, const qr_Options *opt,
             qr_Error *err)
{
    int rc;
    *out = NULL;
    if ((rc = qrS_validate(s, err)) != QR_OK) return rc;
    if ((rc = check_options(s, opt, err)) != QR_OK) return rc;
    return opt->replicas >= 2 ? solve_replicas(out, s, opt, err)
                              : solve_one(out, s, opt, err);
}

/* The path's index into every event (qr_trace_paths). */
typedef struct Indexed {
    qr_PathFn fn;
    void *ud;
    uint64_t path;
} Indexed;

static void indexed(void *ud, const qr_PathEvent *ev)
{
    Indexed *x = ud;
    qr_PathEvent e = *ev;
    e.path = x->path;
    x->fn(x->ud, &e);
}

/* Paths begin .. end-1 one by one; with strict, a path never traced is an
   error, else skipped. */
static int trace_paths(const qr_Scene *s, const qr_Options *opt, uint64_t begin,
                       uint64_t end, int strict, int coords, qr_PathFn fn, void *ud,
                       qr_Error *err)
{
    qrW_Walk w;
    qrW_Tally t = {0}, scratch = {0};
    qrH_Vector h = {0};
    int rc;
    if ((rc = qrS_validate(s, err)) != QR_OK) return rc;
    if ((rc = check_options(s, opt, err)) != QR_OK) return rc;
    if (end > opt->paths || begin > end)
        return qrU_error(err, QR_EINPUT, "paths %llu .. %llu of %llu: no such paths",
                         (unsigned long long)begin, (unsigned long long)end,
                         (unsigned long long)opt->paths);
    if ((rc = qrW_init(&w, s, opt, err)) != QR_OK) return rc;
    double *v = QR_MALLOC((size_t)qrW_numbers_max(&w) * sizeof *v);
    if (!v || qrW_tally_init(&w, &t) || qrW_tally_init(&w, &scratch) ||
        qrH_init(&h, &w.halton, w.dims))
        rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    Indexed x = {fn, ud, 0};
    qrW_Recorder rec = {indexed, &x, coords ? 0 : -1};
    for (uint64_t i = begin; rc == QR_OK && i < end; i++) {
        x.path = i;
        if (qrW_trace_one(&w, &t, &scratch, &h, v, i, &rec) < 0 && strict)
            rc = qrU_error(err, QR_EINPUT, "%s: path %llu is one of the %llu "
                           "the scheduler never traces", s->name,
                           (unsigned long long)i, (unsigned long long)w.untraced);
        /* The tallies are scratch here: keep their sums from growing. */
        if ((i - begin) % 4096 == 4095) {
            qrW_tally_clear(&w, &t);
            qrW_tally_clear(&w, &scratch);
            if (opt->progress && opt->progress(opt->progress_ud, i + 1 - begin, end - begin))
                rc = qrU_error(err, QR_ESTOPPED, "%s: stopped after %llu of %llu "
                               "paths", s->name, (unsigned long long)(i + 1 - begin),
                               (unsigned long long)(end - begin));
        }
    }
    qrH_free(&h);
    QR_FREE(v);
    qrW_tally_free(&t);
    qrW_tally_free(&scratch);
    qrW_free(&w);
    return rc;
}

int qr_trace_path(const qr_Scene *s, const qr_Options *opt, uint64_t i,
                  qr_PathFn fn, void *ud, qr_Error *err)
{
    if (i >= opt->paths)
        return qrU_error(err, QR_EINPUT, "path %llu of %llu: no such path",
                         (unsigned long long)i, (unsigned long long)opt->paths);
    return trace_paths(s, opt, i, i + 1, 1, 1, fn, ud, err);
}

int qr_trace_paths(const qr_Scene *s, const qr_Options *opt, uint64_t begin,
                   uint64_t end, qr_PathFn fn, void *ud, qr_Error *err)
{
    return trace_paths(s, opt, begin, end, 0, 0, fn, ud, err);
}

void qr_solution_free(qr_Solution *sol)
{
    if (!sol) return;
    QR_FREE(sol->elements);
    QR_FREE(sol->sums);
    QR_FREE(sol->stops);
    QR_FREE(sol->done);
    QR_FREE(sol);
}
