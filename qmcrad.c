/* qmcrad.c - the quasi-random walk of [Kel96] section 3.1: particles leave
   the emitters, path i is driven by the i-th Halton vector, each reflection
   attenuates the particle's power by rho / rho_bar instead of killing it,
   and the scheduler fixes in advance how many paths continue past each
   reflection. The power arriving on every element gives its radiosity.

   The sections of ALGORITHM.md, in the order of this file: scene quantities
   (section 2), the scheduler (section 4), one path (sections 3 and 4), the
   solve loop, then the element table.

   Invariant: path i is a pure function of (scene, N, i). Its numbers come
   from the Halton vector of index i (or from the i-th block of the drand48
   stream), never from state left by other paths, so any range of indices
   traced alone deposits the same powers.

   References
   [Kel96]  A. Keller, Quasi-Monte Carlo Radiosity, Rendering Techniques '96.
   [HW64]   J. H. Halton, G. B. Smith, Algorithm 247: Radical-inverse
            quasi-random point sequence, CACM 7(12), 1964.
   [SWZ96]  P. Shirley, C. Wang, K. Zimmerman, Monte Carlo techniques for
            direct lighting calculations, ACM TOG 15(1), 1996.
   [Duff17] T. Duff et al., Building an orthonormal basis, revisited, JCGT
            6(1), 2017.
   [CA74]   H.-C. Chen, Y. Asau, On generating random variates from an
            empirical distribution, AIIE Transactions 6(2), 1974.
   [WBW13]  S. Woop, C. Benthin, I. Wald, Watertight ray/triangle
            intersection, JCGT 2(1), 2013 (bvh.c).
   [Ize13]  T. Ize, Robust BVH ray traversal, JCGT 2(2), 2013 (bvh.c).
   [Wal07]  I. Wald, On fast construction of SAH-based bounding volume
            hierarchies, IEEE RT 2007 (bvh.c). */
/* clock_gettime, sysconf, sigaction: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "qr_internal.h"

#define PI 3.14159265358979323846
#define BLOCK 4096  /* paths a worker takes at a time */
/* drand48 [ALGORITHM.md section 6]: x' = (a x + c) mod 2^48. */
#define LCG_A 0x5DEECE66Dull
#define LCG_C 0xBull
#define LCG_MASK ((1ull << 48) - 1)

/* What a reflection reads of the triangle it hit, together: 32 bytes,
   aligned, so one cache line and never two (three separate arrays were
   three misses a ray in the large scenes). */
typedef struct Face {
    double n[3];             /* the unit front normal */
    uint32_t first, ksub;    /* cut into ksub^2 elements, first .. */
} Face;
_Static_assert(QR_MAX_ELEMENTS <= UINT32_MAX, "Face.first holds an element index");

/* The scene as the walk sees it, read-only while tracing: per triangle its
   area, unit front normal and elements; per material rho / rho_bar; the
   emitters' cumulative distribution; the scheduler's ranges. */
typedef struct Walk {
    const qr_Scene *scene;
    const qr_Options *opt;
    qr_Bvh bvh;
    double *area;
    Face *face;
    size_t nelements;
    double (*atten)[3];      /* per material: rho / rho_bar, (3.3) */
    double rho_bar;
    size_t nemit;
    int32_t *emit;           /* triangle of emitter k */
    double *cdf;             /* P(k) = sum_{m<=k} p_m, cdf[nemit-1] = 1 */
    qr_Guide guide;          /* the emitter of v0, by the cdf */
    double (*w0)[3];         /* P_k / (p_k N), the starting power */
    double (*eframe)[2][3];  /* the frame (t, b) about emitter k's normal */
    double unit, inv_unit;   /* fixed-point quantum of the power sums */
    qr_Range ranges[QR_MAX_DIMS / 2];
    int nranges;
    uint64_t untraced;
    qr_HaltonTable halton;
} Walk;

/* What one worker has deposited. Powers are sums of integers in units of
   Walk.unit, so they do not depend on the order of the additions: any
   number of threads, any split of the paths, gives the same bits. */
typedef struct Tally {
    int64_t (*phi)[3];       /* per element */
    int64_t escaped[3];
    uint64_t rays;
} Tally;

int qr_error(qr_Error *err, int code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
        err->code = code;
    }
    return code;
}

qr_Options qr_options_default(void)
{
    qr_Options o;
    memset(&o, 0, sizeof o);
    o.paths = 1000000;
    o.sequence = QR_SEQ_HALTON;
    o.subdiv = 1;
    return o;
}

/* ---- drand48 ------------------------------------------------------------- */

uint64_t qr_lcg_seed(uint64_t seed)
{
    return (((seed & 0xFFFFFFFFull) << 16) | 0x330E) & LCG_MASK;  /* srand48 */
}

/* n steps at once: the affine map x -> a x + c composed with itself by
   squaring, all mod 2^48 (unsigned arithmetic wraps mod 2^64, a multiple). */
uint64_t qr_lcg_skip(uint64_t x, uint64_t n)
{
    uint64_t a = LCG_A, c = LCG_C, A = 1, C = 0;
    while (n) {
        if (n & 1) {
            A = A * a;
            C = C * a + c;
        }
        c = (a + 1) * c;
        a = a * a;
        n >>= 1;
    }
    return (A * x + C) & LCG_MASK;
}

double qr_lcg_next(uint64_t *x)
{
    *x = (LCG_A * *x + LCG_C) & LCG_MASK;
    return (double)*x / 281474976710656.0;  /* 2^48: exact, in [0,1) */
}

/* ---- Scene quantities (section 2) ---------------------------------------- */

static double mean3(const double v[3])
{
    return (v[0] + v[1] + v[2]) / 3;  /* s(.), the scalar of an RGB value */
}

double qr_unit_normal(const double a[3], const double b[3], const double c[3],
                      double n[3])
{
    double e1[3], e2[3];
    for (int k = 0; k < 3; k++) {
        e1[k] = b[k] - a[k];
        e2[k] = c[k] - a[k];
    }
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (int k = 0; k < 3; k++) n[k] = len > 0 ? n[k] / len : 0;
    return len;
}

/* The area of triangle t and its unit front normal n. */
static double tri_normal(const qr_Scene *s, const qr_Triangle *t, double n[3])
{
    return qr_unit_normal(s->vertices[t->v[0]], s->vertices[t->v[1]],
                          s->vertices[t->v[2]], n) / 2;
}

/* The orthonormal frame (t, b, n) about the unit vector n [Duff17]. */
static inline void frame_of(const double n[3], double t[3], double b[3])
{
    double sign = copysign(1.0, n[2]);
    double a = -1 / (sign + n[2]), c = n[0] * n[1] * a;
    t[0] = 1 + sign * n[0] * n[0] * a;
    t[1] = sign * c;
    t[2] = -sign * n[0];
    b[0] = c;
    b[1] = sign + n[1] * n[1] * a;
    b[2] = -n[1];
}

static double longest_edge(const qr_Scene *s, const qr_Triangle *t)
{
    double m = 0;
    for (int e = 0; e < 3; e++) {
        const double *a = s->vertices[t->v[e]], *b = s->vertices[t->v[(e + 1) % 3]];
        double d = sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                        (a[2] - b[2]) * (a[2] - b[2]));
        if (d > m) m = d;
    }
    return m;
}

static void walk_free(Walk *w)
{
    qr_bvh_free(&w->bvh);
    qr_halton_table_free(&w->halton);
    free(w->area);
    free(w->face);
    free(w->atten);
    free(w->emit);
    free(w->cdf);
    free(w->guide.cell);
    free(w->w0);
    free(w->eframe);
}

/* How many elements each triangle gets: subdiv^2, or with max_edge the
   least K^2 whose edges are all at most max_edge. */
static int walk_elements(Walk *w, const qr_Options *opt, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    size_t total = 0;
    for (size_t i = 0; i < s->ntriangles; i++) {
        double k = opt->subdiv;
        if (opt->max_edge > 0) {
            k = ceil(longest_edge(s, &s->triangles[i]) / opt->max_edge);
            if (k < 1) k = 1;
        }
        if (k * k > (double)(QR_MAX_ELEMENTS - total))
            return qr_error(err, QR_EINPUT, "%s: more than %d elements; use a "
                            "larger --max-edge or a smaller --subdiv", s->name,
                            QR_MAX_ELEMENTS);
        w->face[i].ksub = (uint32_t)k;
        w->face[i].first = (uint32_t)total;  /* < QR_MAX_ELEMENTS */
        total += (size_t)(k * k);
    }
    w->nelements = total;
    return QR_OK;
}

/* Areas, normals, rho_bar, and the start distribution p_k (section 2). */
static int walk_init(Walk *w, const qr_Scene *s, const qr_Options *opt,
                     qr_Error *err)
{
    size_t nt = s->ntriangles;
    uint64_t n = opt->paths;
    memset(w, 0, sizeof *w);
    w->scene = s;
    w->opt = opt;
    w->area = malloc((nt + 1) * sizeof *w->area);
    w->face = aligned_alloc(sizeof *w->face, (nt + 1) * sizeof *w->face);
    w->atten = malloc((s->nmaterials + 1) * sizeof *w->atten);
    w->emit = malloc((nt + 1) * sizeof *w->emit);
    w->cdf = malloc((nt + 1) * sizeof *w->cdf);
    w->w0 = malloc((nt + 1) * sizeof *w->w0);
    if (!w->area || !w->face || !w->atten ||
        !w->emit || !w->cdf || !w->w0) {
        walk_free(w);
        return qr_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    }

    /* rho_bar = sum |A_k| s(rho_k) / sum |A_k|, area-weighted. */
    double total = 0, reflect = 0, emitted = 0;
    for (size_t i = 0; i < nt; i++) {
        const qr_Material *m = &s->materials[s->triangles[i].material];
        w->area[i] = tri_normal(s, &s->triangles[i], w->face[i].n);
        total += w->area[i];
        reflect += w->area[i] * mean3(m->kd);
        if (w->area[i] > 0 && mean3(m->ke) > 0) {
            emitted += w->area[i] * mean3(m->ke);
            w->emit[w->nemit] = (int32_t)i;
            w->cdf[w->nemit++] = emitted;
        }
    }
    if (nt == 0 || s->ndegenerate == nt) {
        walk_free(w);
        return qr_error(err, QR_EINPUT, nt ? "%s: all %zu triangles have zero "
                        "area" : "%s: the scene has no triangles", s->name, nt);
    }
    if (w->nemit == 0) {
        walk_free(w);
        return qr_error(err, QR_EINPUT,
                        "%s: the scene has no light: no face of non-zero area "
                        "has a material with Ke > 0", s->name);
    }
    w->rho_bar = total > 0 ? reflect / total : 0;
    if (w->rho_bar >= 1) {
        walk_free(w);
        return qr_error(err, QR_EINPUT,
                        "%s: every surface reflects all light (Kd = 1): the "
                        "Neumann series does not converge", s->name);
    }
    for (size_t m = 0; m < s->nmaterials; m++)
        for (int c = 0; c < 3; c++)
            w->atten[m][c] = w->rho_bar > 0 ? s->materials[m].kd[c] / w->rho_bar
                                            : 0;

    /* p_k = |A_k| s(Le_k) / sum; w_0 = P_k / (p_k N) = pi sum Le_k / (s(Le_k) N). */
    for (size_t k = 0; k < w->nemit; k++) {
        const double *le = s->materials[s->triangles[w->emit[k]].material].ke;
        w->cdf[k] /= emitted;
        for (int c = 0; c < 3; c++)
            w->w0[k][c] = PI * emitted * le[c] / (mean3(le) * (double)n);
    }
    w->cdf[w->nemit - 1] = 1;
    w->eframe = malloc(w->nemit * sizeof *w->eframe);
    for (size_t k = 0; w->eframe && k < w->nemit; k++)
        frame_of(w->face[w->emit[k]].n, w->eframe[k][0], w->eframe[k][1]);
    if (!w->eframe || qr_guide_init(&w->guide, w->cdf, w->nemit) != QR_OK) {
        walk_free(w);
        return qr_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    }
    int rc = walk_elements(w, opt, err);
    if (rc == QR_OK) rc = qr_bvh_build(&w->bvh, s, err);
    if (rc != QR_OK) walk_free(w);
    return rc;
}

/* The fixed-point quantum. A path continued past reflection j carries at
   most w0_max g^j, g = max rho / rho_bar, and the schedule says how many
   do, so the sum B of all deposits in units of w0_max is bounded in
   advance; the unit w0_max 2^-s with 2^s B <= 2^62 keeps every sum below
   2^62 (no overflow), and s <= 52 keeps a deposit's rounding below 2^-53
   of w0_max's when B allows it (it does for N < 2^30 at g < 2). */
static void walk_unit(Walk *w)
{
    double g = 1, w0max = 0, bound = 0;
    for (size_t m = 0; m < w->scene->nmaterials; m++)
        for (int c = 0; c < 3; c++) g = fmax(g, w->atten[m][c]);
    for (size_t k = 0; k < w->nemit; k++)
        for (int c = 0; c < 3; c++) w0max = fmax(w0max, w->w0[k][c]);
    for (int r = 0; r < w->nranges; r++) {
        double count = (double)(w->ranges[r].end - w->ranges[r].begin), sum = 0;
        for (int l = 0; l <= w->ranges[r].reflections; l++) sum += pow(g, l);
        bound += count * sum;
    }
    int s = (int)floor(62 - log2(fmax(bound, 1)));
    if (s > 52) s = 52;
    w->unit = ldexp(w0max, -s);
    w->inv_unit = 1 / w->unit;
}

/* ---- The scheduler (section 4) ------------------------------------------- */

/* [Kel96] section 3.1, line by line; start is a double as in the paper. */
int qr_schedule(uint64_t n, double rho_bar, qr_Range *ranges, int max,
                uint64_t *untraced)
{
    int j = 0;
    double start = (double)n;
    uint64_t end = n;
    for (;;) {
        end = (uint64_t)start;
        start *= rho_bar;
        if ((uint64_t)start >= end) break;
        if (j == max) return -1;
        ranges[j].begin = (uint64_t)start;
        ranges[j].end = end;
        ranges[j].reflections = j;
        j++;
    }
    /* The loop stops once floor(start) no longer falls: paths 0..end-1
       are then never traced (README, "Departures"). */
    *untraced = end;
    return j;
}

/* ---- Elements ---------------------------------------------------------------- */

/* Element K x K grid of a triangle: in units of 1/K of the barycentric
   weights (b1, b2) of corners b and c, row j holds the upward cells
   (i,j),(i+1,j),(i,j+1) at 2i and the downward cells (i+1,j),(i+1,j+1),
   (i,j+1) at 2i+1, after the j(2K-j) cells of the rows below. */
size_t qr_element_local(uint32_t K, double b1, double b2)
{
    if (K == 1) return 0;
    double x = b1 * K, y = b2 * K;
    long i = (long)x, j = (long)y;
    if (i < 0) i = 0;
    if (j < 0) j = 0;
    if (j > (long)K - 1) j = (long)K - 1;
    if (i > (long)K - 1 - j) i = (long)K - 1 - j;
    int down = (x - (double)i) + (y - (double)j) >= 1 && i + j <= (long)K - 2;
    return (size_t)(j * (2 * (long)K - j) + 2 * i + down);
}

/* A grid point of triangle t: i/K, j/K of the way to b and c. Points on an
   edge are computed from the edge's endpoints in index order, so the two
   triangles that share the edge compute the same bits (raster.c welds
   vertices by position). */
static void grid_point(const qr_Scene *s, int32_t t, uint32_t K, uint32_t i,
                       uint32_t j, double x[3])
{
    const qr_Triangle *tr = &s->triangles[t];
    int32_t va = tr->v[0], vb = tr->v[1], vc = tr->v[2];
    int32_t p = -1, q = -1;
    uint32_t k = 0;
    if (j == 0) { p = va; q = vb; k = i; }
    else if (i == 0) { p = va; q = vc; k = j; }
    else if (i + j == K) { p = vb; q = vc; k = j; }
    if (p >= 0) {
        if (p > q) { int32_t sw = p; p = q; q = sw; k = K - k; }
        const double *a = s->vertices[p], *b = s->vertices[q];
        double f = (double)k / K;
        for (int c = 0; c < 3; c++)
            x[c] = k == 0 ? a[c] : k == K ? b[c] : a[c] + f * (b[c] - a[c]);
        return;
    }
    const double *a = s->vertices[va], *b = s->vertices[vb], *c = s->vertices[vc];
    double fb = (double)i / K, fc = (double)j / K;
    for (int m = 0; m < 3; m++)
        x[m] = a[m] + fb * (b[m] - a[m]) + fc * (c[m] - a[m]);
}

static void element_corners(const qr_Scene *s, int32_t t, uint32_t K,
                            size_t local, double p[3][3])
{
    uint32_t j = 0;
    while ((size_t)(j + 1) * (2 * K - j - 1) <= local) j++;
    size_t in_row = local - (size_t)j * (2 * K - j);
    uint32_t i = (uint32_t)(in_row / 2);
    if (in_row % 2 == 0) {
        grid_point(s, t, K, i, j, p[0]);
        grid_point(s, t, K, i + 1, j, p[1]);
        grid_point(s, t, K, i, j + 1, p[2]);
    } else {
        grid_point(s, t, K, i + 1, j, p[0]);
        grid_point(s, t, K, i + 1, j + 1, p[1]);
        grid_point(s, t, K, i, j + 1, p[2]);
    }
}

/* ---- One path (sections 3 and 4) ----------------------------------------- */

/* cos(2 pi v) and sin(2 pi v) for v in [0, 1], without libm: w = 4 v is
   the angle in quarter turns, exact; q = round(w) the quarter, f = w - q
   in [-1/2, 1/2] the rest, exact too (Sterbenz), and t = f pi / 2 in
   [-pi/4, pi/4]. There cos t and sin t are their Taylor series to t^16
   and t^15 (the first terms left out, t^18 / 18! and t^17 / 17!, are below
   2e-18 and 5e-17), summed by Estrin's scheme in powers of x = t^2 so that
   the additions do not wait on one another; turning by q quarters swaps
   and negates them, exactly. The error is below 3e-16 (tested against long
   double); libm's cos(2 * PI * v) is off by up to 4e-16 already from
   rounding its argument. */
static inline void turn(double v, double *c, double *s)
{
    static const double sign_c[4] = {1, -1, -1, 1}, sign_s[4] = {1, 1, -1, -1};
    double w = 4 * v;
    int q = (int)(w + 0.5);
    double t = (w - q) * (PI / 2);
    double x = t * t, x2 = x * x, x4 = x2 * x2;
    double cos_t = (1 - x * 0.5) + x2 * (1.0 / 24 - x * (1.0 / 720)) +
                   x4 * ((1.0 / 40320 - x * (1.0 / 3628800)) +
                         x2 * (1.0 / 479001600 - x * (1.0 / 87178291200))) +
                   x4 * x4 * (1.0 / 20922789888000);
    double sin_t = t * ((1 - x * (1.0 / 6)) + x2 * (1.0 / 120 - x * (1.0 / 5040)) +
                        x4 * ((1.0 / 362880 - x * (1.0 / 39916800)) +
                              x2 * (1.0 / 6227020800 - x * (1.0 / 1307674368000))));
    double cs[2] = {cos_t, sin_t};
    q &= 3;
    *c = sign_c[q] * cs[q & 1];
    *s = sign_s[q] * cs[(q & 1) ^ 1];
}

/* The walk's helpers are static inline: called, each would make trace_path
   spill its live doubles around the call (every xmm register is the
   caller's to save), about 2 ns a ray (docs/PERFORMANCE.md). The qr_
   versions are the same, for the tests. */
void qr_turn(double v, double *c, double *s)
{
    turn(v, c, s);
}

/* A cosine-distributed direction [ALGORITHM.md section 3], theta =
   asin(sqrt(u)), phi = 2 pi v, in two steps: l in the frame of the normal,
   which needs only (u, v), then d = l[0] t + l[1] b + l[2] n in the frame
   (t, b, n) of [Duff17] about the unit vector n. */
static inline void cosine_local(double u, double v, double l[3])
{
    double r = sqrt(u), c, s;
    turn(v, &c, &s);
    l[0] = c * r;
    l[1] = s * r;
    l[2] = sqrt(1 - u);
}

/* d = l[0] t + l[1] b + l[2] n. */
static inline void from_frame(const double t[3], const double b[3],
                              const double n[3], const double l[3], double d[3])
{
    for (int k = 0; k < 3; k++) d[k] = l[0] * t[k] + l[1] * b[k] + l[2] * n[k];
}

static inline void to_frame(const double n[3], const double l[3], double d[3])
{
    double t[3], b[3];
    frame_of(n, t, b);
    from_frame(t, b, n, l, d);
}

void qr_cosine_dir(const double n[3], double u, double v, double d[3])
{
    double l[3];
    cosine_local(u, v, l);
    to_frame(n, l, d);
}

/* A ray origin on triangle tri at barycentric (b1, b2), moved 1e-7 of the
   way to the centroid. Low-discrepancy points land exactly on vertices and
   edges (u = 0 when v_0 is a boundary of P, path 0 is all zeros), and a ray
   from a room's corner edge would pass the floor at t = 0 and leak; inside
   by 1e-7 of the triangle, the floor is met at t > 0, and a coplanar
   neighbour is never met (its edge tests fail by a margin ~10^9 times the
   rounding). The shift moves a sample by 1e-7 of an edge at most. */
static inline void ray_origin(const qr_Scene *s, int32_t tri, double b1,
                              double b2, double x[3])
{
    const double shrink = 1 - 3e-7;
    b1 = 1e-7 + shrink * b1;
    b2 = 1e-7 + shrink * b2;
    const qr_Triangle *t = &s->triangles[tri];
    const double *a = s->vertices[t->v[0]], *b = s->vertices[t->v[1]],
                 *c = s->vertices[t->v[2]];
    for (int k = 0; k < 3; k++)
        x[k] = (1 - b1 - b2) * a[k] + b1 * b[k] + b2 * c[k];
}

/* [CA74]: cell c covers [c / ncells, (c + 1) / ncells) and holds the
   answer for its lower end; as cdf rises, that of any v in the cell is the
   same or a later one, found by a short scan (with ncells >= 2 n, rarely
   more than one step). No rounding anywhere: ncells is a power of two, so
   c / ncells and v ncells are exact. */
int qr_guide_init(qr_Guide *g, const double *cdf, size_t n)
{
    QR_ASSERT(n >= 1 && n <= UINT32_MAX);
    g->cdf = cdf;
    g->n = n;
    g->ncells = 2;
    while (g->ncells < 2 * n) g->ncells *= 2;
    if (!(g->cell = malloc(g->ncells * sizeof *g->cell))) return QR_ENOMEM;
    for (size_t c = 0, k = 0; c < g->ncells; c++) {
        double v = (double)c / (double)g->ncells;
        while (k + 1 < n && cdf[k] <= v) k++;
        g->cell[c] = (uint32_t)k;
    }
    return QR_OK;
}

static inline size_t guide_find(const qr_Guide *g, double v)
{
    size_t c = (size_t)(v * (double)g->ncells);
    size_t k = g->cell[c < g->ncells ? c : g->ncells - 1];
    while (k + 1 < g->n && g->cdf[k] <= v) k++;
    return k;
}

size_t qr_guide_find(const qr_Guide *g, double v)
{
    return guide_find(g, v);
}

/* Adds power to a fixed-point sum; the rounding depends on power alone. */
static void deposit(const Walk *w, int64_t sum[3], const double power[3])
{
    for (int c = 0; c < 3; c++)
        sum[c] += (int64_t)(power[c] * w->inv_unit + 0.5);
}

/* Traces one particle with j reflections on the numbers v[0 .. 2j+3]. */
static void trace_path(const Walk *w, Tally *tally, const double *v, int j)
{
    const qr_Scene *s = w->scene;
    double x[3], d[3], n[3], power[3];

    /* v_0: choose the emitter k, P(k-1) <= v_0 < P(k), then rescale v_0
       inside that interval. */
    size_t k = guide_find(&w->guide, v[0]);
    double lo = k > 0 ? w->cdf[k - 1] : 0;
    double u = (v[0] - lo) / (w->cdf[k] - lo);
    if (u >= 1) u = 0x1.fffffffffffffp-1;  /* rounding only; keeps s < 1 */
    int32_t tri = w->emit[k];

    /* (u, v_1): start point, area preserving [SWZ96]; s = sqrt(u). */
    double sq = sqrt(u);
    ray_origin(s, tri, sq * (1 - v[1]), sq * v[1], x);
    memcpy(power, w->w0[k], sizeof power);

    /* (v_2, v_3): first direction, about the emitter's front normal (its
       frame made once, in walk_init). */
    double local[3];
    cosine_local(v[2], v[3], local);
    from_frame(w->eframe[k][0], w->eframe[k][1], w->face[tri].n, local, d);

    for (int l = 0;; l++) {
        qr_Hit hit;
        /* The next direction in its frame needs no hit: computed before
           the cast, it runs alongside the cast's first steps instead of
           delaying the next ray (docs/PERFORMANCE.md). */
        double next[3] = {0, 0, 0};
        if (l < j) cosine_local(v[2 * l + 4], v[2 * l + 5], next);
        tally->rays++;
        if (!qr_bvh_intersect(&w->bvh, x, d, INFINITY, tri, &hit)) {
            deposit(w, tally->escaped, power);
            return;
        }
        /* Phi_k(x_{l+1}) += w: deposit on the element hit. */
        tri = hit.tri;
        const Face *f = &w->face[tri];
        size_t e = f->first + qr_element_local(f->ksub, hit.b1, hit.b2);
        deposit(w, tally->phi[e], power);
        if (l == j) return;

        /* (3.3) w *= rho(x) / rho_bar: fractional absorption. */
        const double *at = w->atten[s->triangles[tri].material];
        for (int c = 0; c < 3; c++) power[c] *= at[c];
        if (power[0] == 0 && power[1] == 0 && power[2] == 0)
            return;  /* every further deposit would add zero */

        /* Reflect into the hemisphere the particle came from, with
           (v_{2l+4}, v_{2l+5}) for reflection l + 1. */
        ray_origin(s, tri, hit.b1, hit.b2, x);
        double sgn = d[0] * f->n[0] + d[1] * f->n[1] + d[2] * f->n[2] > 0 ? -1 : 1;
        for (int c = 0; c < 3; c++) n[c] = sgn * f->n[c];
        to_frame(n, next, d);
    }
}

/* ---- Tracing intervals of paths, on several threads ------------------------- */

static double now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Traces paths begin .. end-1, all with j reflections. */
static void trace_range(const Walk *w, Tally *t, qr_Halton *h, double *v,
                        uint64_t begin, uint64_t end, int j)
{
    int dims = 2 * j + 4;
    if (w->opt->sequence != QR_SEQ_RANDOM) {
        qr_halton_seek(h, begin, dims);
        qr_halton_values(h, v);
        for (uint64_t i = begin; i < end; i++) {
            trace_path(w, t, v, j);
            qr_halton_step(h, v);
        }
    } else {
        /* Path i draws outputs i*QR_MAX_DIMS+1 .. of the drand48 stream. */
        uint64_t x0 = qr_lcg_seed(w->opt->seed);
        for (uint64_t i = begin; i < end; i++) {
            uint64_t x = qr_lcg_skip(x0, i * QR_MAX_DIMS);
            for (int d = 0; d < dims; d++) v[d] = qr_lcg_next(&x);
            trace_path(w, t, v, j);
        }
    }
}

/* Paths a .. b-1 cut into blocks of BLOCK, handed to the workers in turn. */
typedef struct Job {
    const Walk *w;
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
    Tally tally;
    qr_Halton h;
    double *v;
} Worker;

static void *worker_run(void *arg)
{
    Worker *wk = arg;
    Job *job = wk->job;
    const Walk *w = job->w;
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
                trace_range(w, &wk->tally, &wk->h, wk->v, b, e,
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
static int trace_interval(const Walk *w, Worker *wk, int nthreads, Tally *sum,
                          uint64_t a, uint64_t b, uint64_t *done,
                          uint64_t total)
{
    Job job = {w, a, b, a, done, total, 0, PTHREAD_MUTEX_INITIALIZER};
    pthread_t tid[64];
    int started = 0;
    for (int k = 0; k < nthreads; k++) wk[k].job = &job;
    for (int k = 1; k < nthreads; k++)
        if (pthread_create(&tid[k], NULL, worker_run, &wk[k]) == 0) started = k;
        else break;
    worker_run(&wk[0]);  /* if a thread could not start, the others cover */
    for (int k = 1; k <= started; k++) pthread_join(tid[k], NULL);
    pthread_mutex_destroy(&job.lock);
    for (int k = 0; k < nthreads; k++) {
        Tally *t = &wk[k].tally;
        for (size_t e = 0; e < w->nelements; e++)
            for (int c = 0; c < 3; c++) {
                sum->phi[e][c] += t->phi[e][c];
                t->phi[e][c] = 0;
            }
        for (int c = 0; c < 3; c++) {
            sum->escaped[c] += t->escaped[c];
            t->escaped[c] = 0;
        }
        sum->rays += t->rays;
        t->rays = 0;
    }
    return job.stop;
}

/* ---- Results ------------------------------------------------------------------ */

/* The element rows from the sums, powers scaled by scale (previews). */
static void solution_fill(qr_Solution *sol, const Walk *w, const Tally *sum,
                          double scale)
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
            element_corners(s, (int32_t)t, (uint32_t)K, e - first, el->p);
            el->area = w->area[t] / ((double)K * K);  /* congruent cells */
            for (int c = 0; c < 3; c++) {
                el->le[c] = m->ke[c];
                el->rho[c] = m->kd[c];
                el->phi[c] = (double)sum->phi[e][c] * w->unit * scale;
                /* (3.4) L = Le + rho E / pi with E = Phi / |A| */
                el->L[c] = el->le[c] + (el->area > 0 ? el->rho[c] * el->phi[c] /
                                                      (PI * el->area) : 0);
            }
        }
        for (int c = 0; c < 3; c++) sol->emitted[c] += PI * w->area[t] * m->ke[c];
    }
    for (int c = 0; c < 3; c++)
        sol->escaped[c] = (double)sum->escaped[c] * w->unit * scale;
    sol->rays = sum->rays;
}

static int online_cpus(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > 64 ? 64 : (int)n;
}

static void workers_free(Worker *wk, int n)
{
    for (int k = 0; wk && k < n; k++) {
        free(wk[k].tally.phi);
        free(wk[k].v);
        qr_halton_free(&wk[k].h);
    }
    free(wk);
}

static int check_options(const qr_Scene *s, const qr_Options *opt,
                         qr_Error *err)
{
    if (opt->paths < 1 || opt->paths > QR_MAX_PATHS)
        return qr_error(err, QR_EINPUT, "paths must be 1 .. 2^36, not %llu",
                        (unsigned long long)opt->paths);
    if (opt->shard_end > opt->paths || opt->shard_begin > opt->shard_end ||
        (opt->shard_begin > 0 && opt->shard_end == 0))
        return qr_error(err, QR_EINPUT, "the shard %llu .. %llu is not inside "
                        "0 .. %llu", (unsigned long long)opt->shard_begin,
                        (unsigned long long)opt->shard_end,
                        (unsigned long long)opt->paths);
    if (!qr_sequence_name(opt->sequence))
        return qr_error(err, QR_EINPUT, "unknown sequence %d", (int)opt->sequence);
    if (opt->subdiv < 1 || opt->subdiv > 4096 || !(opt->max_edge >= 0) ||
        opt->threads < 0 || opt->threads > 64)
        return qr_error(err, QR_EINPUT, "%s: subdiv must be 1 .. 4096, "
                        "max_edge >= 0, threads 0 .. 64", s->name);
    return QR_OK;
}

int qr_solve(qr_Solution **out, const qr_Scene *s, const qr_Options *opt,
             qr_Error *err)
{
    Walk w;
    Tally sum = {0};
    Worker *wk = NULL;
    qr_Solution *sol = NULL;
    int rc, nthreads = opt->threads > 0 ? opt->threads : online_cpus();
    *out = NULL;
    if ((rc = check_options(s, opt, err)) != QR_OK) return rc;
    double tb = now_seconds();
    if ((rc = walk_init(&w, s, opt, err)) != QR_OK) return rc;
    double build_seconds = now_seconds() - tb;

    w.nranges = qr_schedule(opt->paths, w.rho_bar, w.ranges,
                            QR_MAX_DIMS / 2 - 2, &w.untraced);
    if (w.nranges < 0) {
        walk_free(&w);
        return qr_error(err, QR_EINPUT,
                        "%s: rho_bar = %.6f is so close to 1 that path 0 would "
                        "need more than %d reflections", s->name, w.rho_bar,
                        QR_MAX_DIMS / 2 - 3);
    }
    walk_unit(&w);
    int dims = 2 * (w.nranges > 0 ? w.nranges - 1 : 0) + 4;
    sol = calloc(1, sizeof *sol);
    wk = aligned_alloc(_Alignof(Worker), (size_t)nthreads * sizeof *wk);
    if (wk) memset(wk, 0, (size_t)nthreads * sizeof *wk);
    sum.phi = calloc(w.nelements + 1, sizeof *sum.phi);
    rc = !sol || !wk || !sum.phi ? QR_ENOMEM
                                 : qr_halton_table_init(&w.halton, dims, opt->sequence,
                                                        opt->seed);
    for (int k = 0; rc == QR_OK && k < nthreads; k++) {
        wk[k].tally.phi = calloc(w.nelements + 1, sizeof *wk[k].tally.phi);
        wk[k].v = malloc(dims * sizeof *wk[k].v);
        rc = !wk[k].tally.phi || !wk[k].v ? QR_ENOMEM
                                          : qr_halton_init(&wk[k].h, &w.halton, dims);
    }
    if (rc == QR_OK) {
        sol->elements = calloc(w.nelements + 1, sizeof *sol->elements);
        if (!sol->elements) rc = QR_ENOMEM;
    }
    if (rc != QR_OK) {
        rc = qr_error(err, QR_ENOMEM, "%s: out of memory", s->name);
        goto done;
    }
    sol->nelements = w.nelements;
    sol->sequence = opt->sequence;
    sol->seed = opt->seed;
    sol->paths = opt->paths;
    sol->untraced = w.untraced;
    sol->max_reflections = w.nranges > 0 ? w.nranges - 1 : 0;
    sol->threads = nthreads;
    sol->rho_bar = w.rho_bar;
    sol->unit = w.unit;
    sol->build_seconds = build_seconds;

    uint64_t lo = opt->shard_begin, hi = opt->shard_end ? opt->shard_end
                                                          : opt->paths;
    uint64_t done = 0, n = opt->paths;
    double t0 = now_seconds();
    if (opt->preview_every > 0) {
        /* Figure 5: from path N-1 down; preview with the traced fraction
           scaled up, N / (N - N'). */
        for (uint64_t b = hi; b > lo;) {
            uint64_t a = b - lo > opt->preview_every ? b - opt->preview_every : lo;
            if (trace_interval(&w, wk, nthreads, &sum, a, b, &done, hi - lo))
                goto stopped;
            b = a;
            if (opt->preview) {
                solution_fill(sol, &w, &sum, (double)n / (double)(n - a));
                sol->trace_seconds = now_seconds() - t0;
                if (opt->preview(opt->preview_ud, sol, a) != 0) goto stopped;
            }
        }
    } else if (trace_interval(&w, wk, nthreads, &sum, lo, hi, &done, hi - lo)) {
        goto stopped;
    }
    sol->trace_seconds = now_seconds() - t0;
    solution_fill(sol, &w, &sum, 1);
    *out = sol;
    sol = NULL;
    rc = QR_OK;
    goto done;
stopped:
    rc = qr_error(err, QR_ESTOPPED, "%s: stopped after %llu of %llu paths "
                  "(%.1f%%)", s->name, (unsigned long long)done,
                  (unsigned long long)(hi - lo),
                  100.0 * (double)done / (double)(hi - lo));
done:
    qr_solution_free(sol);
    workers_free(wk, nthreads);
    free(sum.phi);
    walk_free(&w);
    return rc;
}

void qr_solution_free(qr_Solution *sol)
{
    if (!sol) return;
    free(sol->elements);
    free(sol);
}

/* ---- Output ----------------------------------------------------------------- */

int qr_out_open(qr_Out *o, const char *path, qr_Error *err)
{
    struct stat st;
    memset(o, 0, sizeof *o);
    if (strlen(path) >= sizeof o->path)
        return qr_error(err, QR_EIO, "%s: path too long", path);
    strcpy(o->path, path);
    if (!strcmp(path, "-")) {
        o->f = stdout;
        o->direct = 1;
        return QR_OK;
    }
    if (stat(path, &st) == 0 && !S_ISREG(st.st_mode)) {
        /* A device or a pipe: written in place, never replaced. */
        o->direct = 1;
        o->f = fopen(path, "wb");
    } else {
        snprintf(o->tmp, sizeof o->tmp, "%s.tmp.%ld", path, (long)getpid());
        o->f = fopen(o->tmp, "wb");
    }
    if (!o->f)
        return qr_error(err, QR_EIO, "%s: cannot write: %s", path,
                        strerror(errno));
    return QR_OK;
}

void qr_out_abort(qr_Out *o)
{
    if (o->f && o->f != stdout) fclose(o->f);
    if (!o->direct && o->tmp[0]) remove(o->tmp);
    o->f = NULL;
}

int qr_out_close(qr_Out *o, qr_Error *err)
{
    int bad = fflush(o->f) != 0 || ferror(o->f);
    int e = errno;
    if (o->f != stdout && fclose(o->f) != 0 && !bad) {
        bad = 1;
        e = errno;
    }
    o->f = NULL;
    if (!bad && !o->direct && rename(o->tmp, o->path) != 0) {
        bad = 1;
        e = errno;
    }
    if (bad) {
        if (!o->direct) remove(o->tmp);
        return qr_error(err, QR_EIO, "%s: write failed: %s", o->path,
                        strerror(e ? e : EIO));
    }
    return QR_OK;
}

static const char *const sequence_names[] = {"halton", "random",
                                             "halton-scrambled", "halton-faure"};

const char *qr_sequence_name(qr_Sequence s)
{
    return (unsigned)s < 4 ? sequence_names[s] : NULL;
}

int qr_sequence_parse(const char *name, qr_Sequence *seq)
{
    for (int k = 0; k < 4; k++)
        if (!strcmp(name, sequence_names[k])) {
            *seq = (qr_Sequence)k;
            return 0;
        }
    return -1;
}

int qr_solution_save(const qr_Solution *sol, const char *path, qr_Error *err)
{
    qr_Out o;
    int rc = qr_out_open(&o, path, err);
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
    fprintf(f, "# emitted: %.9g %.9g %.9g\n", sol->emitted[0], sol->emitted[1],
            sol->emitted[2]);
    fprintf(f, "# escaped: %.9g %.9g %.9g\n", sol->escaped[0], sol->escaped[1],
            sol->escaped[2]);
    fprintf(f, "# power_unit: %.9g\n", sol->unit);
    fprintf(f, "# index tri area Le_r Le_g Le_b rho_r rho_g rho_b "
               "phi_r phi_g phi_b L_r L_g L_b\n");
    for (size_t i = 0; i < sol->nelements; i++) {
        const qr_Element *e = &sol->elements[i];
        fprintf(f, "%zu %d %.9g", i, e->tri, e->area);
        const double *cols[4] = {e->le, e->rho, e->phi, e->L};
        for (int k = 0; k < 4; k++)
            fprintf(f, " %.9g %.9g %.9g", cols[k][0], cols[k][1], cols[k][2]);
        fputc('\n', f);
    }
    return qr_out_close(&o, err);
}
