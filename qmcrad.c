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
/* pthreads: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <pthread.h>
#include <string.h>

#include "qr_internal.h"

#define PI 3.14159265358979323846
#define BLOCK 4096  /* paths a worker takes at a time */
#define MAX_THREADS 64

/* ---- The walk of [Kel96] 3.1 --------------------------------------------------- */

/* The paper's loop, for the paths lo .. hi-1 of one block:

       start = N, j = 0
       while floor(rho_bar start) < floor(start):
           for i = floor(rho_bar start) .. floor(start) - 1:  TracePath(i, j)
           start = rho_bar start, j = j + 1

   Its ranges of i are the scheduler's, computed once (walk.c, qr_schedule:
   w->ranges, j reflections each; the absorbing walk's are its plan's, a
   guess of each path's length for stepping its numbers). TracePath is
   walk.c's, and the paths of one range are traced in order, their Halton
   vectors stepped from one to the next ([HW64]). Below: the blocks of
   BLOCK paths handed to the threads, their tallies summed, the rows. */
static void walk_block(const qrW_Walk *w, qrW_Tally *tally, qrH_Vector *h, double *v,
                       uint64_t lo, uint64_t hi)
{
    for (int r = 0; r < w->nranges; r++) {
        uint64_t begin = w->ranges[r].begin > lo ? w->ranges[r].begin : lo;
        uint64_t end = w->ranges[r].end < hi ? w->ranges[r].end : hi;
        if (begin < end) qrW_trace_range(w, tally, h, v, begin, end, w->ranges[r].reflections);
    }
}

/* ---- Threads ---------------------------------------------------------------------- */

/* Paths a .. b-1 cut into blocks of BLOCK, handed to the workers in turn;
   or, with stops, the continuations of stops[a .. b-1] (qr_resume). */
typedef struct Job {
    const qrW_Walk *w;
    const qr_Stop *stops;
    uint64_t a, b, next;     /* next: the first not handed out */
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
        /* Once stopped, no block is handed out: every block before next
           is traced whole, so an interrupted run has traced a .. next-1. */
        pthread_mutex_lock(&job->lock);
        uint64_t lo = job->next;
        uint64_t hi = job->b - lo > BLOCK ? lo + BLOCK : job->b;
        int stop = job->stop;
        if (!stop) job->next = hi;
        pthread_mutex_unlock(&job->lock);
        if (lo >= job->b || stop) return NULL;
        for (uint64_t k = lo; job->stops && k < hi; k++)
            qrW_trace_stop(w, &wk->tally, &job->stops[k]);
        if (!job->stops) walk_block(w, &wk->tally, &wk->h, wk->v, lo, hi);
        pthread_mutex_lock(&job->lock);
        *job->done += hi - lo;
        if (w->opt->progress &&
            w->opt->progress(w->opt->progress_ud, *job->done, job->total))
            job->stop = 1;
        pthread_mutex_unlock(&job->lock);
    }
}

/* Traces paths a .. b-1 (or continues stops[a .. b-1]) on the workers and
   adds their tallies to sum. Returns the end of what was traced: b, or
   less if the progress callback stopped it. */
static uint64_t trace_interval(const qrW_Walk *w, Worker *wk, int nthreads,
                               qrW_Tally *sum, const qr_Stop *stops, uint64_t a,
                               uint64_t b, uint64_t *done, uint64_t total)
{
    Job job = {w, stops, a, b, a, done, total, 0, PTHREAD_MUTEX_INITIALIZER};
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
    return job.stop ? job.next : b;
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

/* The element rows of a solution from their sums (rows_from). */
typedef struct Rows {
    qr_Solution *sol;
    const qr_Sum (*phi)[3];
    double divisor;
} Rows;

static void element_rows(void *ud, size_t a, size_t b)
{
    const Rows *r = ud;
    for (size_t e = a; e < b; e++) {
        qr_Element *el = &r->sol->elements[e];
        for (int c = 0; c < 3; c++) {
            el->phi[c] = power_of(qrU_sum_double(r->phi[e][c]), r->sol->sum_exp, r->divisor);
            el->L[c] = radiance(el, c);
        }
    }
}

/* phi, L, escaped and truncated of sol from the sums: per element phi
   (on nthreads threads), then escaped, truncated and the paper's
   per-depth sums level (nlevels of them), divided by divisor. The one
   computation for a solve, its previews, a merge, an MPI reduction and a
   continuation. */
static void rows_from(qr_Solution *sol, const qr_Sum (*phi)[3], const qr_Sum *escaped,
                      const qr_Sum *truncated, const qr_Sum (*level)[3], int nlevels,
                      double divisor, int nthreads)
{
    Rows rows = {sol, phi, divisor};
    qrU_parallel(nthreads, sol->nelements, element_rows, &rows);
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

/* The fixed part of the element rows of triangles a .. b-1: triangle,
   material, corners, area, Le and rho. */
typedef struct Fixed {
    qr_Solution *sol;
    const qrW_Walk *w;
} Fixed;

static void element_fixed(void *ud, size_t a, size_t b)
{
    const Fixed *f = ud;
    const qrW_Walk *w = f->w;
    const qr_Scene *s = w->scene;
    for (size_t t = a; t < b; t++) {
        const qr_Material *m = &s->materials[s->triangles[t].material];
        size_t K = w->face[t].ksub, first = w->face[t].first;
        for (size_t e = first; e < first + K * K; e++) {
            qr_Element *el = &f->sol->elements[e];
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
    }
}

/* What of the rows does not depend on the sums, once a run: the fixed
   part (on sol->threads threads) and the emitted power P0, summed in the
   triangles' order, then the sky's and the sun's. */
static void solution_fixed(qr_Solution *sol, const qrW_Walk *w)
{
    const qr_Scene *s = w->scene;
    Fixed fixed = {sol, w};
    qrU_parallel(sol->threads, s->ntriangles, element_fixed, &fixed);
    memset(sol->emitted, 0, sizeof sol->emitted);
    memset(sol->emitted_sky, 0, sizeof sol->emitted_sky);
    memset(sol->emitted_sun, 0, sizeof sol->emitted_sun);
    for (size_t t = 0; t < s->ntriangles; t++) {
        const qr_Material *m = &s->materials[s->triangles[t].material];
        size_t K = w->face[t].ksub, first = w->face[t].first;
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
    memcpy(sol->emitted_faces, sol->emitted, sizeof sol->emitted);
    for (size_t k = 0; k < w->noutside; k++) {
        const qrO_Light *o = &w->outside[k];
        for (int c = 0; c < 3; c++) {
            double phi = o->gain * o->colour[c];
            (o->sun ? sol->emitted_sun : sol->emitted_sky)[c] = phi;
            sol->emitted[c] += phi;
        }
    }
}

/* The rows' phi and L from the sums, divided by divisor (N; previews: the
   paths traced), on sol->threads threads; the rays and reflections. */
static void solution_fill(qr_Solution *sol, const qrW_Walk *w, const qrW_Tally *sum,
                          double divisor)
{
    rows_from(sol, (const qr_Sum(*)[3])sum->phi, sum->escaped, sum->truncated,
              (const qr_Sum(*)[3])sum->level, sum->level ? QRW_LEVELS : 0, divisor,
              sol->threads);
    sol->rays = sum->rays;
    if (w->absorb) sol->max_reflections = sum->deepest;
}

void qr_solution_resum(qr_Solution *sol)
{
    if (!sol->sums) return;
    size_t n = sol->nelements;
    rows_from(sol, (const qr_Sum(*)[3])sol->sums, sol->sums[n], sol->sums[n + 1],
              (const qr_Sum(*)[3])sol->sums + n + 2, sol->nlevels, (double)sol->paths,
              qrU_cpus());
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
    if (opt->parts > 1 && (opt->part < 0 || opt->part >= opt->parts || !opt->combine ||
                           opt->keep_stops || opt->preview_every))
        return qrU_error(err, QR_EINPUT, "parts: part must be 0 .. parts-1, with "
                         "combine, and without keep_stops or previews");
    if (opt->subdiv < 1 || opt->subdiv > 4096 || !(opt->max_edge >= 0) ||
        opt->threads < 0 || opt->threads > MAX_THREADS)
        return qrU_error(err, QR_EINPUT, "%s: subdiv must be 1 .. 4096, "
                         "max_edge >= 0, threads 0 .. 64", s->name);
    return qrO_check(&opt->outside, err);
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

/* A hash of what the walk's sums depend on: the scene (its geometry,
   materials, texture coordinates and texels) and the options that change
   the paths (the sequence and seed, the walk, specular, the elements);
   not N, which a continuation changes (a partial names it besides); and
   QRW_VERSION, so that a state of a walk that made other paths is
   refused. */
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
                   opt->no_specular, opt->subdiv, opt->max_edge, QRW_VERSION};
    h[6] = qrU_hash(o, sizeof o);
    if (qrO_any(&opt->outside))  /* else 0, as before outside light */
        h[7] = qrU_hash(&opt->outside, sizeof opt->outside);
    return qrU_hash(h, sizeof h);
}

/* ---- Sets of paths ------------------------------------------------------------ */

/* Disjoint intervals [a, b) of path indices, in order, none adjacent:
   the paths a run has traced (qr_Solution.done). nomem: one could not be
   added. */
typedef struct Paths {
    uint64_t (*iv)[2];
    size_t n, cap;
    int nomem;
} Paths;

/* Adds [a, b) to p. */
static void paths_add(Paths *p, uint64_t a, uint64_t b)
{
    if (a >= b) return;
    if (p->n == p->cap) {
        size_t cap = p->cap ? 2 * p->cap : 8;
        void *more = QR_REALLOC(p->iv, cap * sizeof *p->iv);
        if (!more) {
            p->nomem = 1;
            return;
        }
        p->iv = more;
        p->cap = cap;
    }
    size_t k = 0, m = 0;
    while (k < p->n && p->iv[k][1] < a) k++;  /* those wholly before */
    uint64_t lo = a, hi = b;
    for (m = k; m < p->n && p->iv[m][0] <= b; m++) {  /* those it meets */
        if (p->iv[m][0] < lo) lo = p->iv[m][0];
        if (p->iv[m][1] > hi) hi = p->iv[m][1];
    }
    memmove(p->iv + k + 1, p->iv + m, (p->n - m) * sizeof *p->iv);
    p->n = p->n - (m - k) + 1;
    p->iv[k][0] = lo;
    p->iv[k][1] = hi;
}

/* Takes [a, b) out of p. */
static void paths_cut(Paths *p, uint64_t a, uint64_t b)
{
    Paths q = {0};
    for (size_t k = 0; k < p->n; k++) {
        paths_add(&q, p->iv[k][0], p->iv[k][1] < a ? p->iv[k][1] : a);
        paths_add(&q, p->iv[k][0] > b ? p->iv[k][0] : b, p->iv[k][1]);
    }
    QR_FREE(p->iv);
    q.nomem |= p->nomem;
    *p = q;
}

/* How many paths of [a, b) are not in p. */
static uint64_t paths_missing(const Paths *p, uint64_t a, uint64_t b)
{
    uint64_t have = 0;
    for (size_t k = 0; k < p->n; k++) {
        uint64_t lo = p->iv[k][0] > a ? p->iv[k][0] : a, hi = p->iv[k][1] < b ? p->iv[k][1] : b;
        if (lo < hi) have += hi - lo;
    }
    return b - a - have;
}

/* ---- The run ------------------------------------------------------------------- */

/* What a run is doing: the walk and its workers, the sums, the paths of
   its range lo .. hi-1 traced so far (done), and the progress count. */
typedef struct Run {
    const qrW_Walk *w;
    Worker *wk;
    int nthreads;
    qrW_Tally sum;
    uint64_t lo, hi;
    Paths done;
    uint64_t progress, total;
    double t0;
} Run;

/* Traces the paths of lo .. hi-1 not yet done into the sums: in order, or
   for previews from hi - 1 down, each preview_every paths a preview of
   the sums over the paths traced (figure 5: N / (N - N') times the partial
   powers). QR_OK, or QR_ESTOPPED if a callback asked to stop; done holds
   what was traced either way. */
static int run_fresh(Run *r, qr_Solution *sol)
{
    const qr_Options *opt = r->w->opt;
    uint64_t every = opt->preview_every ? opt->preview_every : UINT64_MAX;
    for (uint64_t b = r->hi; b > r->lo;) {
        uint64_t a = b - r->lo > every ? b - every : r->lo;
        /* The gaps of done in a .. b-1, lowest first. */
        Paths todo = {0};
        paths_add(&todo, a, b);
        for (size_t k = 0; k < r->done.n; k++) paths_cut(&todo, r->done.iv[k][0], r->done.iv[k][1]);
        if (todo.nomem) {
            QR_FREE(todo.iv);
            return QR_ENOMEM;
        }
        int stopped = 0;
        for (size_t k = 0; k < todo.n && !stopped; k++) {
            uint64_t end = trace_interval(r->w, r->wk, r->nthreads, &r->sum, NULL,
                                          todo.iv[k][0], todo.iv[k][1], &r->progress,
                                          r->total);
            paths_add(&r->done, todo.iv[k][0], end);
            stopped = end < todo.iv[k][1];
        }
        QR_FREE(todo.iv);
        if (stopped) return QR_ESTOPPED;
        b = a;
        if (opt->preview && opt->preview_every) {
            double left = (double)paths_missing(&r->done, r->lo, r->hi);
            solution_fill(sol, r->w, &r->sum, (double)opt->paths - left);
            sol->trace_seconds = qrU_seconds() - r->t0;
            if (opt->preview(opt->preview_ud, sol, a) != 0) return QR_ESTOPPED;
        }
    }
    return r->done.nomem ? QR_ENOMEM : QR_OK;
}

static int by_path(const void *a, const void *b)
{
    const qr_Stop *x = a, *y = b;
    return (x->path > y->path) - (x->path < y->path);
}

/* A run of stops in path order: stops[at .. at + n - 1]. */
typedef struct Run_of {
    size_t at, n;
    uint64_t first, last;
} Run_of;

static int by_first(const void *a, const void *b)
{
    const Run_of *x = a, *y = b;
    return (x->first > y->first) - (x->first < y->first);
}

/* Sorts the stops by path. A block of paths is traced by one worker, in
   order, and blocks are disjoint ranges: the stops are a few runs in path
   order, and sorting the runs and copying them once is enough (qsort of
   the 88-byte stops themselves, if runs overlap, or memory is short). */
static void sort_stops(qr_Stop **stops, size_t n)
{
    size_t nruns = 0, cap = 0;
    Run_of *run = NULL;
    for (size_t k = 0; k < n; k++) {
        if (nruns && (*stops)[k].path > run[nruns - 1].last) {
            run[nruns - 1].n++;
            run[nruns - 1].last = (*stops)[k].path;
            continue;
        }
        if (nruns == cap) {
            cap = cap ? 2 * cap : 64;
            Run_of *more = QR_REALLOC(run, cap * sizeof *run);
            if (!more) goto fallback;
            run = more;
        }
        run[nruns++] = (Run_of){k, 1, (*stops)[k].path, (*stops)[k].path};
    }
    if (nruns <= 1) goto done;
    qsort(run, nruns, sizeof *run, by_first);
    for (size_t r = 1; r < nruns; r++)
        if (run[r].first <= run[r - 1].last) goto fallback;
    qr_Stop *out = QR_MALLOC(n * sizeof *out);
    if (!out) goto fallback;
    for (size_t r = 0, at = 0; r < nruns; at += run[r++].n)
        memcpy(out + at, *stops + run[r].at, run[r].n * sizeof *out);
    QR_FREE(*stops);
    *stops = out;
    goto done;
fallback:
    qsort(*stops, n, sizeof **stops, by_path);
done:
    QR_FREE(run);
}

/* The run's results into sol: the rows, the integer sums, the paths
   traced, the stops in path order. */
static int run_keep(Run *r, qr_Solution *sol, const qr_Scene *s)
{
    const qrW_Walk *w = r->w;
    size_t n = w->nelements;
    solution_fill(sol, w, &r->sum, (double)w->opt->paths);
    if (r->done.nomem || r->sum.nomem) return QR_ENOMEM;
    /* The summed tally's phi becomes the sums, grown by the rows of
       escaped, truncated and the levels: n rows not copied. */
    sol->sums = QR_REALLOC(r->sum.phi, (n + 2 + (size_t)sol->nlevels) * sizeof *sol->sums);
    if (!sol->sums) return QR_ENOMEM;
    r->sum.phi = NULL;
    memcpy(sol->sums[n], r->sum.escaped, sizeof r->sum.escaped);
    memcpy(sol->sums[n + 1], r->sum.truncated, sizeof r->sum.truncated);
    if (sol->nlevels)
        memcpy(sol->sums + n + 2, r->sum.level, (size_t)sol->nlevels * sizeof *sol->sums);
    sol->shard_begin = r->lo;
    sol->shard_end = r->hi;
    sol->scene_hash = scene_hash(s, w->opt);
    sol->done = r->done.iv;
    sol->ndone = r->done.n;
    r->done.iv = NULL;
    r->done.n = 0;
    if (r->sum.keep) {
        sort_stops(&r->sum.stops, r->sum.nstops);
        sol->stops = r->sum.stops;
        sol->nstops = r->sum.nstops;
        r->sum.stops = NULL;
        r->sum.nstops = r->sum.cap = 0;
    }
    return QR_OK;
}

/* ---- Continuation --------------------------------------------------------------- */

/* A state's checks against this run: the same scene and options, and an N
   at least its own. QR_OK or QR_EINPUT with the message. */
static int state_check(const qr_Solution *st, const qr_Solution *sol, const qrW_Walk *w,
                       const qr_Scene *s, const qr_Options *opt, qr_Error *err)
{
    if (!st->sums || st->replicas > 1)
        return qrU_error(err, QR_EINPUT, "%s: the state keeps no sums", s->name);
    if (!st->state)
        return qrU_error(err, QR_EINPUT, "%s: this is a partial (--partial), not a "
                         "state (--save-state): it keeps no stops to continue from",
                         s->name);
    if (st->scene_hash != scene_hash(s, opt) || st->walk != opt->walk ||
        st->sequence != opt->sequence || st->seed != opt->seed ||
        st->nelements != sol->nelements || st->rho_bar != sol->rho_bar)
        return qrU_error(err, QR_EINPUT, "%s: the state is of another scene or other "
                         "options (sequence, seed, walk, specular, elements), or of "
                         "another version of qmcrad's walk", s->name);
    if (st->sum_exp != sol->sum_exp || st->nlevels != sol->nlevels)
        return qrU_error(err, QR_EINPUT, "%s: the state's sums are in another unit "
                         "(another version of qmcrad?)", s->name);
    if (opt->paths < st->paths)
        return qrU_error(err, QR_EINPUT, "%s: the state is of N = %llu paths; a "
                         "continuation needs -n at least that, not %llu", s->name,
                         (unsigned long long)st->paths, (unsigned long long)opt->paths);
    if (opt->shard_end || opt->replicas >= 2)
        return qrU_error(err, QR_EINPUT, "%s: a continuation keeps the state's paths "
                         "(no --paths, no replicas)", s->name);
    /* What the walk would trust: a file can pass its checksum and still be
       made up. The schedule's untraced paths, and every stop a particle on
       this scene could be. */
    uint64_t untraced = 0;
    qr_Range *r = NULL;
    int depths = 0;
    if (st->walk == QR_WALK_PAPER) {
        if (!(r = QR_MALLOC(QRW_LEVELS * sizeof *r)))
            return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
        depths = qr_schedule(st->paths, st->rho_bar, r, QRW_LEVELS, &untraced);
        if (depths < 0) untraced = UINT64_MAX;
    }
    int rc = QR_OK;
    if (st->untraced != untraced)
        rc = qrU_error(err, QR_EINPUT, "%s: the state's untraced_paths %llu are not "
                       "its schedule's", s->name, (unsigned long long)st->untraced);
    for (size_t k = 0; k < st->nstops && rc == QR_OK; k++) {
        const qr_Stop *p = &st->stops[k];
        int ok = (size_t)p->tri < s->ntriangles && p->reflections <= p->segment &&
                 p->segment < QR_MAX_REFLECTIONS && p->b[0] >= 0 && p->b[1] >= 0 &&
                 p->b[0] + p->b[1] <= 1 + 1e-9 && p->survival > 0 && p->survival <= 1 &&
                 fabs(p->d[0] * p->d[0] + p->d[1] * p->d[1] + p->d[2] * p->d[2] - 1) < 1e-6;
        for (int c = 0; c < 3 && ok; c++)  /* a deposit below 2^120 units */
            ok = p->power[c] >= 0 && p->power[c] * w->inv_unit < 0x1p120;
        if (ok && r) {
            /* The paper's walk stops path i at its j at the state's N, or
               at a smaller one (a continuation stopped before it reached
               the stop): ranges[j] = [begin, end), begin falling as j
               grows. */
            int j = qrW_range_of(r, depths, p->path);
            ok = j >= 0 && p->reflections <= j;
        }
        if (!ok)
            rc = qrU_error(err, QR_EINPUT, "%s: the state's stop %zu (path %llu) is no "
                           "particle of this scene", s->name, k,
                           (unsigned long long)p->path);
    }
    QR_FREE(r);
    return rc;
}

/* The run from state st at the walk's N: its sums, rays and traced paths;
   its range, grown to the new N if it ended at the old; the paper's
   lowest paths that the new N's schedule leaves out taken out of the sums
   (traced again with the old N's j, exactly the deposits they made), and
   those it now traces left to trace; then every stop continued. QR_OK,
   QR_ESTOPPED (the stops not reached are kept as they were), QR_ENOMEM. */
static int run_resume(Run *r, const qr_Solution *st)
{
    const qrW_Walk *w = r->w;
    size_t n = w->nelements;
    r->sum.zero = 0;
    memcpy(r->sum.phi, st->sums, n * sizeof *r->sum.phi);
    memcpy(r->sum.escaped, st->sums[n], sizeof r->sum.escaped);
    memcpy(r->sum.truncated, st->sums[n + 1], sizeof r->sum.truncated);
    if (r->sum.level)
        memcpy(r->sum.level, st->sums + n + 2, QRW_LEVELS * sizeof *r->sum.level);
    r->sum.rays = st->rays;
    r->sum.deepest = w->absorb ? st->max_reflections : 0;
    r->lo = st->shard_begin;
    r->hi = st->shard_end == st->paths ? w->opt->paths : st->shard_end;
    for (size_t k = 0; k < st->ndone; k++) paths_add(&r->done, st->done[k][0], st->done[k][1]);

    uint64_t was = st->untraced, now = w->untraced;
    if (now < was) paths_cut(&r->done, now, was);  /* traced now, not then */
    uint64_t out_lo = was > r->lo ? was : r->lo, out_hi = now < r->hi ? now : r->hi;
    if (out_lo < out_hi) {
        /* Traced then, not now: their deposits taken back. */
        qrW_Tally back;
        uint64_t untraced;
        double *v = QR_MALLOC((size_t)w->dims * sizeof *v);
        qr_Range *then = QR_MALLOC(QRW_LEVELS * sizeof *then);  /* the old N's schedule */
        qrH_Vector h = {0};
        int rc = !v || !then || qrW_tally_init(w, &back) || qrH_init(&h, &w->halton, w->dims);
        int depths = rc ? 0 : qr_schedule(st->paths, st->rho_bar, then, QRW_LEVELS, &untraced);
        for (uint64_t i = out_lo; !rc && i < out_hi; i++) {
            int j = qrW_range_of(then, depths, i);
            if (j >= 0 && !paths_missing(&r->done, i, i + 1))  /* traced then */
                qrW_trace_range(w, &back, &h, v, i, i + 1, j);
        }
        if (!rc) qrW_tally_take(w, &r->sum, &back);
        qrW_tally_free(&back);
        qrH_free(&h);
        QR_FREE(then);
        QR_FREE(v);
        if (rc) return QR_ENOMEM;
    }

    /* The stops, but those of paths never traced now. */
    qr_Stop *go = QR_MALLOC((st->nstops + 1) * sizeof *go);
    if (!go) return QR_ENOMEM;
    size_t ngo = 0;
    for (size_t k = 0; k < st->nstops; k++)
        if (st->stops[k].path >= now) go[ngo++] = st->stops[k];
    r->total = ngo + paths_missing(&r->done, r->lo, r->hi);
    uint64_t end = trace_interval(w, r->wk, r->nthreads, &r->sum, go, 0, ngo,
                                  &r->progress, r->total);
    int rc = QR_OK;
    if (end < ngo) {
        /* Stopped: the stops not reached are kept as they are. */
        rc = QR_ESTOPPED;
        if (r->sum.keep) qrW_tally_keep(&r->sum, go + end, ngo - end);
    }
    QR_FREE(go);
    return r->sum.nomem ? QR_ENOMEM : rc;
}

/* ---- Parts on several processes -------------------------------------------- */

/* Part opt->part of opt->parts of the paths lo .. hi-1, in place: the
   part-th of that many contiguous blocks, their sizes differing by one
   at most. */
static void part_of(const qr_Options *opt, uint64_t *lo, uint64_t *hi)
{
    uint64_t n = *hi - *lo, p = (uint64_t)opt->parts, k = (uint64_t)opt->part;
    uint64_t a = *lo + n / p * k + n % p * k / p;
    uint64_t b = k + 1 == p ? *hi : *lo + n / p * (k + 1) + n % p * (k + 1) / p;
    *lo = a;
    *hi = b;
}

/* The parts' sums added by opt->combine into sol, which becomes the solve
   of all of lo .. hi-1: its rows computed again from the whole sums. */
static int combine_parts(qr_Solution *sol, const qr_Options *opt, uint64_t lo,
                         uint64_t hi, const qr_Scene *s, qr_Error *err)
{
    if (opt->combine(opt->combine_ud, sol) != 0)
        return qrU_error(err, QR_EIO, "%s: the parts' sums could not be combined",
                         s->name);
    sol->shard_begin = lo;
    sol->shard_end = hi;
    if (sol->ndone) {  /* all of it traced, by one part or another */
        sol->ndone = 1;
        sol->done[0][0] = lo;
        sol->done[0][1] = hi;
    }
    qr_solution_resum(sol);
    return QR_OK;
}

/* A solve of opt (qr_solve without replicas), or a continuation of state
   (qr_resume). */
static int run(qr_Solution **out, const qr_Scene *s, const qr_Options *opt,
               const qr_Solution *state, qr_Error *err)
{
    qrW_Walk w;
    Run r = {0};
    qr_Solution *sol = NULL;
    int rc, nthreads = opt->threads > 0 ? opt->threads : qrU_cpus();
    *out = NULL;
    if ((rc = qrW_init(&w, s, opt, err)) != QR_OK) return rc;
    r.w = &w;
    r.nthreads = nthreads;
    if ((rc = solve_alloc(&sol, &r.wk, &r.sum, &w, nthreads)) != QR_OK) {
        rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
        goto done;
    }
    solution_header(sol, &w, nthreads);
    solution_fixed(sol, &w);
    r.sum.keep = opt->keep_stops;
    sol->state = opt->keep_stops != 0;
    for (int k = 0; k < nthreads; k++) r.wk[k].tally.keep = opt->keep_stops;
    r.lo = opt->shard_begin;
    r.hi = opt->shard_end ? opt->shard_end : opt->paths;
    uint64_t lo = r.lo, hi = r.hi;  /* the whole, of all parts */
    if (opt->parts > 1) part_of(opt, &r.lo, &r.hi);
    r.total = r.hi - r.lo;
    r.t0 = qrU_seconds();
    if (state && (rc = state_check(state, sol, &w, s, opt, err)) != QR_OK) goto done;
    rc = state ? run_resume(&r, state) : QR_OK;
    if (rc == QR_OK) rc = run_fresh(&r, sol);
    sol->trace_seconds = qrU_seconds() - r.t0 + (state ? state->trace_seconds : 0);
    if (rc == QR_ENOMEM || (rc == QR_ESTOPPED && !opt->keep_stops)) {
        rc = rc == QR_ENOMEM
           ? qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name)
           : qrU_error(err, QR_ESTOPPED, "%s: stopped after %llu of %llu paths "
                       "(%.1f%%)", s->name, (unsigned long long)r.progress,
                       (unsigned long long)r.total,
                       100.0 * (double)r.progress / (double)(r.total ? r.total : 1));
        goto done;
    }
    int stopped = rc == QR_ESTOPPED;
    if ((rc = run_keep(&r, sol, s)) != QR_OK) {
        rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
        goto done;
    }
    if (opt->parts > 1 && (rc = combine_parts(sol, opt, lo, hi, s, err)) != QR_OK)
        goto done;
    if ((rc = check_finite(sol, s, err)) != QR_OK) goto done;
    if (stopped)  /* the state to resume, as opt->keep_stops asked */
        rc = qrU_error(err, QR_ESTOPPED, "%s: stopped after %llu of %llu paths "
                       "(%.1f%%): the state keeps them", s->name,
                       (unsigned long long)r.progress, (unsigned long long)r.total,
                       100.0 * (double)r.progress / (double)(r.total ? r.total : 1));
    *out = sol;
    sol = NULL;
done:
    qr_solution_free(sol);
    workers_free(r.wk, nthreads);
    qrW_tally_free(&r.sum);
    QR_FREE(r.done.iv);
    qrW_free(&w);
    return rc;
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

/* One solve of all opt->paths paths (qr_solve without replicas). */
static int solve_one(qr_Solution **out, const qr_Scene *s, const qr_Options *opt,
                     qr_Error *err)
{
    return run(out, s, opt, NULL, err);
}

int qr_resume(qr_Solution **out, const qr_Scene *s, const qr_Options *opt,
              const qr_Solution *state, qr_Error *err)
{
    int rc;
    *out = NULL;
    if ((rc = qrS_validate(s, err)) != QR_OK) return rc;
    if ((rc = check_options(s, opt, err)) != QR_OK) return rc;
    return run(out, s, opt, state, err);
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
   replicas taken as equal (their N_r differ by one path at most); the
   same for the area-weighted total sum_k A_k L_k (se_area_L). */
static int solve_replicas(qr_Solution **out, const qr_Scene *s,
                          const qr_Options *opt, qr_Error *err)
{
    int R = opt->replicas, rc = QR_OK;
    uint64_t n = opt->paths;
    qr_Solution *sum = NULL;
    double (*mean)[3] = NULL, (*m2)[3] = NULL;
    double tmean[3] = {0, 0, 0}, tm2[3] = {0, 0, 0};  /* sum_k A_k L_k */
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
        double total[3] = {0, 0, 0};
        for (size_t e = 0; e < one->nelements; e++)
            for (int c = 0; c < 3; c++)
                total[c] += one->elements[e].area * one->elements[e].L[c];
        for (int c = 0; c < 3; c++) {
            double delta = total[c] - tmean[c];
            tmean[c] += delta / (r + 1);
            tm2[c] += delta * (total[c] - tmean[c]);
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
        for (int c = 0; c < 3; c++) {  /* on the mean L, as the rows' sum */
            sum->area_L[c] = 0;
            for (size_t e = 0; e < sum->nelements; e++)
                sum->area_L[c] += sum->elements[e].area * sum->elements[e].L[c];
            sum->se_area_L[c] = sqrt(tm2[c] / ((double)R * (R - 1)));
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

int qr_trace_paths_told(const qr_Scene *s, const qr_Options *opt, uint64_t begin,
                        uint64_t end, qr_PathFn fn, void *ud, qr_Error *err)
{
    return trace_paths(s, opt, begin, end, 0, 1, fn, ud, err);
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
