/* bench.c - `make bench`: how fast qmcrad's ray caster and walk are.

   Scenes: the Cornell box, two procedural rooms full of icospheres (about
   10^5 and 10^6 triangles, lit by panels under the ceiling), and the
   conference room of the paper's figure 6, scenes/conference-lit.obj (331k
   triangles as an exporter wrote them, gzipped, and six panels). Per
   scene: BVH build time, nodes and bytes per triangle; closest-hit rays per
   second for two kinds of incoherent rays (random origins in the scene's box
   with random directions, and diffuse bounce rays: cosine directions from
   random points on the surfaces), on one thread and on all; the walk's
   paths and rays per second; and, when built with Embree 3 (bench/embree.c,
   optional), the same rays through rtcIntersect1 and qmcrad's ratio to it,
   in Embree's default mode and in its watertight one (RTC_SCENE_FLAG_ROBUST),
   which is what qmcrad's caster always is.

   Figures only: nothing here passes or fails. */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "qr_internal.h"
#include "bench.h"

#define PI 3.14159265358979323846

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static uint64_t rng = 0x9E3779B97F4A7C15ull;
static double rnd(void)  /* xorshift64*: bench inputs only */
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return (double)((rng * 2685821657736338717ull) >> 11) * 0x1p-53;
}

/* ---- Building scenes ------------------------------------------------------- */

void bench_bounds(const qr_Scene *s, double lo[3], double hi[3])
{
    for (int k = 0; k < 3; k++) {
        lo[k] = HUGE_VAL;
        hi[k] = -HUGE_VAL;
    }
    for (size_t i = 0; i < s->nvertices; i++)
        for (int k = 0; k < 3; k++) {
            lo[k] = fmin(lo[k], s->vertices[i][k]);
            hi[k] = fmax(hi[k], s->vertices[i][k]);
        }
}

typedef struct Builder {
    qr_Scene *s;
    size_t vcap, tcap;
} Builder;

static int32_t add_vertex(Builder *b, double x, double y, double z)
{
    qr_Scene *s = b->s;
    if (s->nvertices == b->vcap) {
        b->vcap = b->vcap ? 2 * b->vcap : 1024;
        s->vertices = realloc(s->vertices, b->vcap * sizeof *s->vertices);
    }
    s->vertices[s->nvertices][0] = x;
    s->vertices[s->nvertices][1] = y;
    s->vertices[s->nvertices][2] = z;
    return (int32_t)s->nvertices++;
}

static void add_tri(Builder *b, int32_t v0, int32_t v1, int32_t v2, int32_t m)
{
    qr_Scene *s = b->s;
    if (s->ntriangles == b->tcap) {
        b->tcap = b->tcap ? 2 * b->tcap : 1024;
        s->triangles = realloc(s->triangles, b->tcap * sizeof *s->triangles);
    }
    qr_Triangle *t = &s->triangles[s->ntriangles++];
    t->v[0] = v0;
    t->v[1] = v1;
    t->v[2] = v2;
    t->material = m;
}

static int32_t add_material(qr_Scene *s, const char *name, double kd, double ke)
{
    s->materials = realloc(s->materials, (s->nmaterials + 1) * sizeof *s->materials);
    qr_Material *m = &s->materials[s->nmaterials];
    memset(m, 0, sizeof *m);
    snprintf(m->name, sizeof m->name, "%s", name);
    for (int c = 0; c < 3; c++) {
        m->kd[c] = kd;
        m->ke[c] = ke;
    }
    return (int32_t)s->nmaterials++;
}

/* A quad a, a+u, a+u+v, a+v, front along u x v. */
static void add_quad(Builder *b, const double a[3], const double u[3],
                     const double v[3], int32_t m)
{
    int32_t p = add_vertex(b, a[0], a[1], a[2]);
    add_vertex(b, a[0] + u[0], a[1] + u[1], a[2] + u[2]);
    add_vertex(b, a[0] + u[0] + v[0], a[1] + u[1] + v[1], a[2] + u[2] + v[2]);
    add_vertex(b, a[0] + v[0], a[1] + v[1], a[2] + v[2]);
    add_tri(b, p, p + 1, p + 2, m);
    add_tri(b, p, p + 2, p + 3, m);
}

/* An icosphere of 20 * 4^level faces, outward, centre c, radius r. */
static void add_sphere(Builder *b, const double c[3], double r, int level,
                       int32_t m)
{
    static const double t = 1.6180339887498949;
    static const double base[12][3] = {
        {-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
        {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    static const int faces[20][3] = {
        {0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9},
        {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2},
        {3, 2, 6}, {3, 6, 8}, {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10},
        {8, 6, 7}, {9, 8, 1}};
    int n = 1 << level;  /* each face as an n x n triangular grid */
    for (int f = 0; f < 20; f++) {
        const double *A = base[faces[f][0]], *B = base[faces[f][1]],
                     *C = base[faces[f][2]];
        int32_t first = (int32_t)b->s->nvertices;
        for (int j = 0; j <= n; j++)
            for (int i = 0; i + j <= n; i++) {
                double p[3], len = 0;
                for (int k = 0; k < 3; k++) {
                    p[k] = A[k] + (B[k] - A[k]) * i / n + (C[k] - A[k]) * j / n;
                    len += p[k] * p[k];
                }
                len = sqrt(len);
                add_vertex(b, c[0] + r * p[0] / len, c[1] + r * p[1] / len,
                           c[2] + r * p[2] / len);
            }
        /* Index of grid point (i, j): rows j hold n - j + 1 points. */
#define AT(i, j) (first + (j) * (n + 1) - (j) * ((j) - 1) / 2 + (i))
        for (int j = 0; j < n; j++)
            for (int i = 0; i + j < n; i++) {
                add_tri(b, AT(i, j), AT(i + 1, j), AT(i, j + 1), m);
                if (i + j + 1 < n)
                    add_tri(b, AT(i + 1, j), AT(i + 1, j + 1), AT(i, j + 1), m);
            }
#undef AT
    }
}

/* A 20 x 5 x 20 room, y up, with spheres of 1280 triangles resting in a
   jittered grid, and 6 light panels under the ceiling. */
static qr_Scene *procedural_room(size_t target)
{
    Builder b = {calloc(1, sizeof(qr_Scene)), 0, 0};
    rng = 0x9E3779B97F4A7C15ull ^ target;  /* the same room for any scene list */
    snprintf(b.s->name, sizeof b.s->name, "room-%zuk", target / 1000);
    int32_t wall = add_material(b.s, "wall", 0.7, 0), obj = add_material(b.s, "obj", 0.5, 0),
            lamp = add_material(b.s, "lamp", 0.8, 20);
    double X = 20, Y = 5, Z = 20;
    double o[3] = {0, 0, 0}, ex[3] = {X, 0, 0}, ey[3] = {0, Y, 0}, ez[3] = {0, 0, Z};
    double top[3] = {0, Y, 0}, right[3] = {X, 0, 0}, back[3] = {0, 0, Z};
    add_quad(&b, o, ez, ex, wall);     /* floor, +y */
    add_quad(&b, top, ex, ez, wall);   /* ceiling, -y */
    add_quad(&b, o, ey, ez, wall);     /* x = 0, +x */
    add_quad(&b, right, ez, ey, wall); /* x = X, -x */
    add_quad(&b, o, ex, ey, wall);     /* z = 0, +z */
    add_quad(&b, back, ey, ex, wall);  /* z = Z, -z */
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 2; k++) {
            double a[3] = {3 + 6 * i, Y - 0.01, 5 + 8 * k}, u[3] = {2, 0, 0},
                   w[3] = {0, 0, 2};
            add_quad(&b, a, u, w, lamp);  /* u x w = -y: facing down */
        }
    size_t count = target / 1280 + 1;
    int side = (int)ceil(sqrt((double)count));
    double cell = X / side;
    for (size_t n = 0; n < count; n++) {
        double r = cell * (0.2 + 0.2 * rnd());
        double c[3] = {cell * ((double)(n % (size_t)side) + 0.5) + 0.1 * cell * (rnd() - 0.5),
                       r + (Y - 2 * r) * 0.6 * rnd(),
                       cell * ((double)(n / (size_t)side) + 0.5) + 0.1 * cell * (rnd() - 0.5)};
        add_sphere(&b, c, r, 3, obj);
    }
    return b.s;
}

/* ---- Rays ------------------------------------------------------------------ */

/* Kind 0: random origins in the box, random directions. Kind 1: diffuse
   bounce rays from random points on the triangles (area-weighted), cosine
   distributed about the normal, either side. */
static void make_rays(const qr_Scene *s, int kind, size_t n, BenchRays *r)
{
    rng = 0x9E3779B97F4A7C15ull + (uint64_t)kind;  /* the same rays every run */
    r->n = n;
    r->o = malloc(n * sizeof *r->o);
    r->d = malloc(n * sizeof *r->d);
    r->skip = malloc(n * sizeof *r->skip);
    double lo[3], hi[3];
    bench_bounds(s, lo, hi);
    double *cdf = malloc(s->ntriangles * sizeof *cdf), total = 0, nrm[3];
    for (size_t t = 0; t < s->ntriangles; t++) {
        const int32_t *v = s->triangles[t].v;
        total += 0.5 * qrU_unit_normal(s->vertices[v[0]], s->vertices[v[1]],
                                      s->vertices[v[2]], nrm);
        cdf[t] = total;
    }
    for (size_t i = 0; i < n; i++) {
        double *o = r->o[i], *d = r->d[i];
        r->skip[i] = -1;
        if (kind == 0) {
            for (int k = 0; k < 3; k++) o[k] = lo[k] + rnd() * (hi[k] - lo[k]);
            double z = 2 * rnd() - 1, p = 2 * PI * rnd(), q = sqrt(1 - z * z);
            d[0] = q * cos(p);
            d[1] = q * sin(p);
            d[2] = z;
            continue;
        }
        double x = rnd() * total;
        size_t a = 0, b = s->ntriangles - 1;
        while (a < b) {
            size_t m = (a + b) / 2;
            if (x < cdf[m]) b = m;
            else a = m + 1;
        }
        const qr_Triangle *t = &s->triangles[a];
        const double *A = s->vertices[t->v[0]], *B = s->vertices[t->v[1]],
                     *C = s->vertices[t->v[2]];
        double u = rnd(), v = rnd();
        if (u + v > 1) { u = 1 - u; v = 1 - v; }
        for (int k = 0; k < 3; k++) o[k] = (1 - u - v) * A[k] + u * B[k] + v * C[k];
        qrU_unit_normal(A, B, C, nrm);
        if (rnd() < 0.5)
            for (int k = 0; k < 3; k++) nrm[k] = -nrm[k];
        double q = rnd(), ph = rnd();
        qrW_cosine_dir(nrm, q, ph, d);
        r->skip[i] = (int32_t)a;
    }
    free(cdf);
}

static void free_rays(BenchRays *r)
{
    free(r->o);
    free(r->d);
    free(r->skip);
}

/* ---- The walk's own rays ----------------------------------------------------

   The bench is linked with -Wl,--wrap=qrB_intersect (GNU ld, lld): the
   walk's calls arrive here first and, while recording, are kept, so that
   the caster can be timed on exactly the rays the walk casts. The bench's
   own casts call __real_qrB_intersect and bypass this. */
int __real_qrB_intersect(const qrB_Bvh *bvh, const double o[3],
                            const double d[3], double tmax, int32_t skip,
                            qrB_Hit *hit);
int __wrap_qrB_intersect(const qrB_Bvh *bvh, const double o[3],
                            const double d[3], double tmax, int32_t skip,
                            qrB_Hit *hit);

static BenchRays *recording;  /* set only around a walk on one thread */
static size_t record_cap;
static int count_calls;         /* --cast only, on one thread: */
static uint64_t wrapped_calls;  /* the library's own calls (callgrind's divisor) */

int __wrap_qrB_intersect(const qrB_Bvh *bvh, const double o[3],
                            const double d[3], double tmax, int32_t skip,
                            qrB_Hit *hit)
{
    BenchRays *r = recording;
    if (count_calls) wrapped_calls++;  /* never on threads: a shared line */
    if (r && r->n < record_cap) {
        memcpy(r->o[r->n], o, sizeof r->o[0]);
        memcpy(r->d[r->n], d, sizeof r->d[0]);
        r->skip[r->n++] = skip;
    }
    return __real_qrB_intersect(bvh, o, d, tmax, skip, hit);
}

/* The first n rays of a walk of paths paths on one thread. */
static int record_walk(const qr_Scene *s, uint64_t paths, size_t n,
                       BenchRays *r)
{
    qr_Options opt = qr_options_default();
    qr_Solution *sol;
    qr_Error err;
    r->n = 0;
    r->o = malloc(n * sizeof *r->o);
    r->d = malloc(n * sizeof *r->d);
    r->skip = malloc(n * sizeof *r->skip);
    if (!r->o || !r->d || !r->skip) return -1;
    opt.paths = paths;
    opt.threads = 1;
    record_cap = n;
    recording = r;
    int rc = qr_solve(&sol, s, &opt, &err);
    recording = NULL;
    if (rc != QR_OK) return -1;
    qr_solution_free(sol);
    return 0;
}

/* ---- Casting ------------------------------------------------------------------ */

typedef struct Slice {
    const qrB_Bvh *bvh;
    const BenchRays *r;
    size_t a, b;
    size_t hits;
} Slice;

static void *cast_slice(void *arg)
{
    Slice *s = arg;
    qrB_Hit h;
    size_t hits = 0;  /* local: the slices share a cache line */
    for (size_t i = s->a; i < s->b; i++)
        hits += (size_t)__real_qrB_intersect(s->bvh, s->r->o[i], s->r->d[i],
                                                INFINITY, s->r->skip[i], &h);
    s->hits = hits;
    return NULL;
}

/* Mrays/s of the rays on T threads, the faster of two passes (the first
   is sometimes slowed by the machine); sets *hits. */
static double cast(const qrB_Bvh *bvh, const BenchRays *r, int threads,
                   size_t *hits)
{
    pthread_t tid[64];
    Slice sl[64];
    double best = HUGE_VAL;
    for (int pass = 0; pass < 2; pass++) {
        double t0 = now();
        for (int k = 0; k < threads; k++) {
            sl[k] = (Slice){bvh, r, r->n * (size_t)k / (size_t)threads,
                            r->n * (size_t)(k + 1) / (size_t)threads, 0};
            if (k > 0) pthread_create(&tid[k], NULL, cast_slice, &sl[k]);
        }
        cast_slice(&sl[0]);
        for (int k = 1; k < threads; k++) pthread_join(tid[k], NULL);
        double t = now() - t0;
        best = t < best ? t : best;
    }
    *hits = 0;
    for (int k = 0; k < threads; k++) *hits += sl[k].hits;
    return (double)r->n / best / 1e6;
}

/* ---- The report -------------------------------------------------------------- */

/* The walk of paths paths on T threads, the faster of two runs, as each
   cast is; NULL (and a message) if it fails. */
static qr_Solution *timed_walk(const qr_Scene *s, uint64_t paths, int threads,
                               qr_Walk walk)
{
    qr_Solution *best = NULL;
    for (int run = 0; run < 2; run++) {
        qr_Options opt = qr_options_default();
        qr_Solution *sol;
        qr_Error err;
        opt.paths = paths;
        opt.threads = threads;
        opt.walk = walk;
        if (qr_solve(&sol, s, &opt, &err) != QR_OK) {
            printf("walk: %s\n", err.message);
            qr_solution_free(best);
            return NULL;
        }
        if (!best || sol->trace_seconds < best->trace_seconds) {
            qr_solution_free(best);
            best = sol;
        } else {
            qr_solution_free(sol);
        }
    }
    return best;
}

/* The rays of kind 0, 1 or 2 (the walk's: the first n of paths paths on
   one thread) into r: 0, or -1 with a message. */
static int rays_of(const qr_Scene *s, int kind, size_t n, uint64_t paths, BenchRays *r)
{
    if (kind < 2) {
        make_rays(s, kind, n, r);
        return 0;
    }
    if (record_walk(s, paths, n, r) == 0) return 0;
    printf("walk: out of memory recording its rays\n");
    free_rays(r);
    return -1;
}

static const char *const kinds[3] = {"random rays in the box", "diffuse bounce rays",
                                     "the walk's own rays"};

#ifdef QRB_COUNT
/* The counting build (bench/counts): per ray, the wide nodes the traversal
   visits, the blocks of four it pre-tests in floats and the triangles it
   gives the exact test, on each kind of ray and in the walk itself. */
static void count_scene(qr_Scene *s, size_t nrays, uint64_t paths)
{
    qr_Error err;
    qrB_Bvh bvh;
    printf("\n== %s: %zu triangles\n", s->name, s->ntriangles);
    if (qrB_build(&bvh, s, &err) != QR_OK) {
        printf("build: %s\n", err.message);
        return;
    }
    for (int kind = 0; kind < 3; kind++) {
        BenchRays r;
        if (rays_of(s, kind, nrays, paths / 4, &r)) break;
        Slice sl = {&bvh, &r, 0, r.n, 0};
        memset(&qrB_counts, 0, sizeof qrB_counts);
        cast_slice(&sl);
        double n = (double)qrB_counts.rays;
        printf("%-24s per ray: %.1f nodes, %.1f blocks of 4, %.2f exact triangle tests; "
               "%.1f%% hit\n", kinds[kind], qrB_counts.nodes / n, qrB_counts.blocks / n,
               qrB_counts.exact / n, 100.0 * (double)sl.hits / (double)r.n);
        free_rays(&r);
    }
    qrB_free(&bvh);
    qr_Options opt = qr_options_default();
    qr_Solution *sol;
    opt.paths = paths;
    opt.threads = 1;  /* on this thread, whose counts these are */
    memset(&qrB_counts, 0, sizeof qrB_counts);
    if (qr_solve(&sol, s, &opt, &err) != QR_OK) {
        printf("walk: %s\n", err.message);
        return;
    }
    double n = (double)qrB_counts.rays;
    printf("%-24s per ray: %.1f nodes, %.1f blocks of 4, %.2f exact triangle tests "
           "(%llu paths, %.0f rays)\n", "the walk itself", qrB_counts.nodes / n,
           qrB_counts.blocks / n, qrB_counts.exact / n, (unsigned long long)paths, n);
    qr_solution_free(sol);
}
#endif

/* --cast KIND (tools/counters.sh, under callgrind): the rays of one kind
   cast once by qmcrad on this thread and twice by Embree in its default
   mode, and how many calls each function had, to divide callgrind's
   counts by. */
static void cast_scene(qr_Scene *s, int kind, size_t nrays, uint64_t paths)
{
    qr_Error err;
    qrB_Bvh bvh;
    BenchRays r;
    if (qrB_build(&bvh, s, &err) != QR_OK) {
        printf("build: %s\n", err.message);
        return;
    }
    wrapped_calls = 0;
    count_calls = 1;
    if (rays_of(s, kind, nrays, paths, &r) == 0) {
        Slice sl = {&bvh, &r, 0, r.n, 0};
        cast_slice(&sl);
        double me;
        int embree = bench_embree(s, &r, &bvh, 0, &me, NULL) == 0;
        printf("== %s, %s: calls qrB_intersect %llu rtcIntersect1 %llu\n", s->name,
               kinds[kind], (unsigned long long)(wrapped_calls + r.n),
               (unsigned long long)(embree ? 2 * r.n : 0));
        free_rays(&r);
    }
    qrB_free(&bvh);
}

static void bench_scene(qr_Scene *s, size_t nrays, uint64_t paths, int threads)
{
    qr_Error err;
    qrB_Bvh bvh;
    printf("\n== %s: %zu triangles\n", s->name, s->ntriangles);
    double t0 = now();
    if (qrB_build(&bvh, s, &err) != QR_OK) {
        printf("build: %s\n", err.message);
        return;
    }
    double build = now() - t0;
    size_t bytes = qrB_bytes(&bvh);
    printf("BVH build %.1f ms (1 thread), %zu nodes, %.1f bytes per triangle\n",
           1e3 * build, bvh.nnodes, (double)bytes / (double)s->ntriangles);
    double walk_rays_m1 = 0;  /* the caster on the walk's rays, 1 thread */
    double embree[3] = {0}, ratio[3] = {0};  /* Embree's rate, qmcrad's over it */
    for (int kind = 0; kind < 3; kind++) {
        BenchRays r;
        size_t hits1, hitsT;
        if (rays_of(s, kind, nrays, paths / 4, &r)) break;
        double m1 = cast(&bvh, &r, 1, &hits1);
        double mt = cast(&bvh, &r, threads, &hitsT);
        if (kind == 2) walk_rays_m1 = m1;
        printf("%-24s 1 thread %6.2f Mrays/s, %d threads %6.2f Mrays/s "
               "(x%.2f), %.1f%% hit", kinds[kind], m1, threads, mt, mt / m1,
               100.0 * (double)hits1 / (double)r.n);
        double me, mr;
        size_t agree;
        if (bench_embree(s, &r, &bvh, 0, &me, &agree) == 0 &&
            bench_embree(s, &r, &bvh, 1, &mr, NULL) == 0) {
            printf(", Embree %.2f Mrays/s: ratio %.2f (same hit on %.3f%%); "
                   "robust %.2f: ratio %.2f", me, m1 / me,
                   100.0 * (double)agree / (double)r.n, mr, m1 / mr);
            embree[kind] = me;
            ratio[kind] = m1 / me;
        }
        printf("\n");
        free_rays(&r);
    }
    qrB_free(&bvh);

    double walk_mrays[2] = {0};
    for (int pass = 0; pass < 2; pass++) {
        int t = pass ? threads : 1;
        qr_Solution *sol = timed_walk(s, paths, t, QR_WALK_ABSORB);
        if (!sol) return;
        double mrays = (double)sol->rays / sol->trace_seconds / 1e6;
        walk_mrays[pass] = mrays;
        printf("walk, %d thread%s: %llu paths, %llu rays, %.2f s: %.3f Mpaths/s, "
               "%.2f Mrays/s (rho_bar %.3f)", t, pass ? "s" : "",
               (unsigned long long)paths, (unsigned long long)sol->rays,
               sol->trace_seconds, (double)paths / sol->trace_seconds / 1e6,
               mrays, sol->rho_bar);
        if (pass == 0 && walk_rays_m1 > 0)
            printf("; %.3f of the caster's rate on its rays", mrays / walk_rays_m1);
        printf("\n");
        qr_solution_free(sol);
    }
    /* Issue 30's targets, in one line (docs/PERFORMANCE.md). */
    if (embree[1] > 0)
        printf("targets: the walk on 1 thread %.2f of Embree's rate on bounce rays "
               "(>= 0.65); random rays %.2f of Embree's (>= 0.8); the walk on %d "
               "threads x%.2f (>= 1.9)\n", walk_mrays[0] / embree[1], ratio[0],
               threads, walk_mrays[1] / walk_mrays[0]);
    else
        printf("targets: the walk on %d threads x%.2f (>= 1.9); the ratios to "
               "Embree need a build with it\n", threads, walk_mrays[1] / walk_mrays[0]);
    /* What each walk costs a path (docs/NUMERICS.md, "Departures"). */
    double per[2], secs[2], cut[2];
    for (int k = 0; k < 2; k++) {
        qr_Solution *sol = timed_walk(s, paths, threads,
                                      k ? QR_WALK_PAPER : QR_WALK_ABSORB);
        if (!sol) return;
        per[k] = (double)sol->rays / (double)paths;
        secs[k] = sol->trace_seconds;
        cut[k] = 0;
        for (int c = 0; c < 3; c++)
            if (sol->emitted[c] > 0)
                cut[k] = fmax(cut[k], sol->truncated[c] / sol->emitted[c]);
        qr_solution_free(sol);
    }
    printf("rays a path: absorb %.3f (%.2f s, %.3g%% truncated), paper %.3f "
           "(%.2f s, %.3g%% truncated), %d threads\n", per[0], secs[0],
           100 * cut[0], per[1], secs[1], 100 * cut[1], threads);
}

/* A scene as OBJ and MTL files at path (path.mtl beside it): 0 or -1. */
static int write_obj(const qr_Scene *s, const char *path)
{
    char mtl[600];
    snprintf(mtl, sizeof mtl, "%s.mtl", path);
    FILE *f = fopen(mtl, "w"), *g = f ? fopen(path, "w") : NULL;
    if (!g) {
        if (f) fclose(f);
        return -1;
    }
    for (size_t m = 0; m < s->nmaterials; m++)
        fprintf(f, "newmtl %s\nKd %.17g %.17g %.17g\nKe %.17g %.17g %.17g\n",
                s->materials[m].name, s->materials[m].kd[0], s->materials[m].kd[1],
                s->materials[m].kd[2], s->materials[m].ke[0], s->materials[m].ke[1],
                s->materials[m].ke[2]);
    const char *base = strrchr(mtl, '/');
    fprintf(g, "mtllib %s\n", base ? base + 1 : mtl);
    for (size_t v = 0; v < s->nvertices; v++)
        fprintf(g, "v %.17g %.17g %.17g\n", s->vertices[v][0], s->vertices[v][1],
                s->vertices[v][2]);
    int32_t m = -1;
    for (size_t t = 0; t < s->ntriangles; t++) {
        const qr_Triangle *tr = &s->triangles[t];
        if (tr->material != m) fprintf(g, "usemtl %s\n", s->materials[m = tr->material].name);
        fprintf(g, "f %d %d %d\n", tr->v[0] + 1, tr->v[1] + 1, tr->v[2] + 1);
    }
    int bad = ferror(f) | ferror(g);
    bad |= fclose(f) | fclose(g);
    return bad ? -1 : 0;
}

/* The whole job as a user runs it (issue 19): ./qmcrad on obj with 10^6
   paths, 2 threads and a table, and its own split of the time (the
   summary's last line) into part[]: load, BVH, set-up, walk, table, all.
   0, or -1 (and a message) without the summary. */
static int run_job(const char *obj, double part[6])
{
    char cmd[1200], line[600], job[600] = "";
    snprintf(cmd, sizeof cmd, "./qmcrad -n 1e6 -j 2 --elements /tmp/qmcrad-bench-job.el %s 2>&1",
             obj);
    FILE *p = popen(cmd, "r");
    if (!p) return -1;
    while (fgets(line, sizeof line, p))
        if (strstr(line, "the job:")) snprintf(job, sizeof job, "%s", line);
    pclose(p);
    remove("/tmp/qmcrad-bench-job.el");
    double picture, pct;
    if (sscanf(job, "qmcrad: the job: load %lf s, BVH %lf s, set-up %lf s, walk %lf s, "
                    "table %lf s, picture %lf s; the walk %lf%% of %lf s",
               &part[0], &part[1], &part[2], &part[3], &part[4], &picture, &pct,
               &part[5]) != 8) {
        printf("job: no summary from '%s'\n", cmd);
        return -1;
    }
    return 0;
}

static int by_value(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The jobs on objs, in rounds rounds interleaved (each round runs every
   job once, so that a slow spell of the machine touches all alike): each
   round's split, then the medians of the parts and the range of the
   target ratio, (load + BVH + set-up + table) / walk, whose target is at
   most 1. */
static void bench_jobs(const char *const *objs, const char *const *labels, int njobs,
                       int rounds)
{
    enum { MAX_ROUNDS = 15 };
    double part[4][MAX_ROUNDS][6];
    int ok[4] = {0};
    if (rounds > MAX_ROUNDS) rounds = MAX_ROUNDS;
    printf("\n== the job: qmcrad -n 1e6 -j 2 --elements, %d rounds interleaved\n", rounds);
    for (int r = 0; r < rounds; r++)
        for (int j = 0; j < njobs; j++) {
            double *p = part[j][r];
            if (run_job(objs[j], p) != 0) continue;
            ok[j]++;
            printf("round %d, %-10s %.2f s in all: load %.2f, BVH %.2f, set-up %.2f, walk "
                   "%.2f, table %.2f s; ratio %.2f\n", r + 1, labels[j], p[5], p[0], p[1],
                   p[2], p[3], p[4], (p[0] + p[1] + p[2] + p[4]) / p[3]);
        }
    for (int j = 0; j < njobs; j++) {
        if (ok[j] != rounds) continue;
        double med[6], ratio[MAX_ROUNDS];
        for (int k = 0; k < 6; k++) {
            double v[MAX_ROUNDS];
            for (int r = 0; r < rounds; r++) v[r] = part[j][r][k];
            qsort(v, (size_t)rounds, sizeof *v, by_value);
            med[k] = v[rounds / 2];
        }
        for (int r = 0; r < rounds; r++) {
            const double *p = part[j][r];
            ratio[r] = (p[0] + p[1] + p[2] + p[4]) / p[3];
        }
        qsort(ratio, (size_t)rounds, sizeof *ratio, by_value);
        printf("job, %s, medians: %.2f s in all: load %.2f, BVH %.2f, set-up %.2f, walk "
               "%.2f, table %.2f s; the walk %.0f%%; (load + BVH + set-up + table) / walk "
               "%.2f .. %.2f (target <= 0.5)\n", labels[j], med[5], med[0], med[1], med[2],
               med[3], med[4], 100 * med[3] / med[5], ratio[0], ratio[rounds - 1]);
    }
}

/* Usage: bench [--rays N] [--rounds R] [--cast KIND] [conference.obj [scene
   ...]]; scenes are cornell, room1e5, room1e6 and conference, all by
   default. --cast 0, 1 or 2 only casts rays of that kind (random, bounce,
   the walk's) once for callgrind (tools/counters.sh). */
static int wanted(int argc, char **argv, const char *name)
{
    if (argc <= 2) return 1;
    for (int k = 2; k < argc; k++)
        if (strcmp(argv[k], name) == 0) return 1;
    return 0;
}

/* One scene as the mode asks: the counting build's counts, one kind cast
   for callgrind, or the timings. */
static void one_scene(qr_Scene *s, size_t nrays, uint64_t paths, int threads, int cast)
{
#ifdef QRB_COUNT
    (void)threads, (void)cast, (void)bench_scene, (void)cast_scene;  /* not counted */
    count_scene(s, nrays, paths);
#else
    if (cast >= 0) cast_scene(s, cast, nrays, paths);
    else bench_scene(s, nrays, paths, threads);
#endif
}

int main(int argc, char **argv)
{
    int threads = (int)sysconf(_SC_NPROCESSORS_ONLN), rounds = 3, cast = -1;
    size_t nrays = 2000000;
    uint64_t paths = 1000000;
    while (argc > 2 && !strncmp(argv[1], "--", 2)) {
        if (!strcmp(argv[1], "--rays")) nrays = (size_t)atol(argv[2]);
        else if (!strcmp(argv[1], "--rounds")) rounds = atoi(argv[2]);
        else if (!strcmp(argv[1], "--cast")) cast = atoi(argv[2]);
        else break;
        argv[2] = argv[0];
        argv += 2;
        argc -= 2;
    }
    if (nrays < 1000 || rounds < 1 || cast > 2) {
        fprintf(stderr, "bench: --rays at least 1000, --rounds at least 1, --cast 0 .. 2\n");
        return 2;
    }
    if (cast >= 0) paths = nrays / 2;  /* enough for nrays of the walk's rays */
    const char *conf = argc > 1 ? argv[1] : "scenes/conference-lit.obj";
    if (threads < 1) threads = 1;
    if (threads > 64) threads = 64;
    printf("qmcrad %s bench%s, %d threads; %zu rays per kind\n", QR_VERSION,
#ifdef QRB_COUNT
           " (counting build)",
#else
           "",
#endif
           threads, nrays);
    qr_Scene *s;
    qr_Error err;
    const char *objs[2], *labels[2];
    int njobs = 0, jobs = cast < 0;
#ifdef QRB_COUNT
    jobs = 0;
#endif
    if (wanted(argc, argv, "cornell") &&
        qr_scene_load(&s, "scenes/cornell.obj", &err) == QR_OK) {
        one_scene(s, nrays, paths, threads, cast);
        qr_scene_free(s);
    }
    if (wanted(argc, argv, "room1e5")) {
        s = procedural_room(100000);
        one_scene(s, nrays, paths, threads, cast);
        qr_scene_free(s);
    }
    const char *room = "/tmp/qmcrad-bench-room1e6.obj";
    if (wanted(argc, argv, "room1e6")) {
        s = procedural_room(1000000);
        one_scene(s, nrays, paths, threads, cast);
        if (jobs && write_obj(s, room) == 0) {
            objs[njobs] = room;
            labels[njobs++] = "room1e6";
        }
        qr_scene_free(s);
    }
    if (wanted(argc, argv, "conference")) {
        if (qr_scene_load(&s, conf, &err) == QR_OK) {
            one_scene(s, nrays, paths, threads, cast);
            qr_scene_free(s);
            objs[njobs] = conf;
            labels[njobs++] = "conference";
        } else {
            printf("\n(%s: skipped)\n", err.message);
        }
    }
    if (jobs && njobs) bench_jobs(objs, labels, njobs, rounds);
    remove(room);
    remove("/tmp/qmcrad-bench-room1e6.obj.mtl");
    return 0;
}
