/* trace.c - the final pass of the paper's figure 6 ([Kel96] 3.2 and 5): a
   ray-traced picture over the walk's solution. Each pixel averages K x K
   camera rays. At a camera ray's hit x the radiance is

       L(x) = Le(x) + specular(x) + rho(x) / pi (E_direct(x) + E_indirect(x))

   - Le(x): the emission, on an emitter's front side (the walk emits into
     the front hemisphere only).
   - specular(x): a mirror's (illum 3, 5) reflection traced exactly, a
     glossy lobe's by one sample of it, times Ks (Kd and Ks scaled as the
     walk scales them), to a depth limit; beyond it the hit's solution value
     L - Le + Le(front) is taken: the specular light past the limit is left
     out, a bias of at most (max Ks)^depth of the radiance.
   - E_direct: S shadow rays, each to a uniform point of an emitter chosen
     half by its power (|A| s(Le), the walk's p_k) and half by the
     importance below: Le(y) cos_x cos_y / r^2 / p(y), weighted against
     the gather rays that meet the same light by the balance heuristic
     (Veach 1997), unbiased.
   - E_indirect: G cosine-distributed gather rays, pi times the mean of
     what each reads at its hit y: the solution's diffuse radiance without
     emission, L(y) - Le(y) (the emission is the shadow rays' part), plus,
     where y is specular, what its reflection brings, the emission
     included past a mirror (a lamp seen in a mirror is no shadow ray's)
     but not past a glossy lobe: that light, a glossy caustic, is left out
     (found by chance it is a bright speckle), a bias, small where Ks is;
     through a surface that reflects under 1/4, on by Russian roulette.
   - A glossy lobe's highlights of the lights by the shadow rays, weighted
     against its one sample by the balance heuristic; a hit reached by a
     specular bounce gets a quarter of the rays of the one before.

   Numbers: every sample's are hashed from (pixel, sample, use), so a pixel
   is a pure function of its coordinates: the same bytes for any thread
   count. Within a pixel the K x K camera samples are stratified, the S and
   G rays a Hammersley set turned by a hashed offset (Cranley-Patterson).

   The importance of the shadow rays ([Kel96] section 5, [SWZ96]): the
   walk's particles leaving the lights tell each element which emitters'
   first hits arrived there. The pass traces the first min(N, 2^17) paths
   of the solve again (qr_trace_paths) and keeps, per element, the counts
   of up to IMPORTANT emitters whose first segment hit it (IMPORTANT * 8 +
   4 bytes an element). A shadow ray at x chooses its emitter from the
   mixture 1/2 p_k (by power) + 1/2 c_k / C (x's element's counts), so
   every emitter keeps a density of at least p_k / 2: unbiased wherever an
   element sees a light its particles missed. */
/* pthreads: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

#define PI 3.14159265358979323846
#define IMPORTANT 4   /* emitters counted per element */

/* An element's first hits: up to IMPORTANT emitter triangles and their
   counts, and the total of those counted (0: none, power alone). */
typedef struct Importance {
    int32_t tri[IMPORTANT];
    uint32_t count[IMPORTANT];
    uint32_t total;
} Importance;

/* What the pass reads: the scene, its BVH and normals, each triangle's
   first element and cut, the emitters and their distribution, each
   material's specular part and its scaled Kd, Ks. */
typedef struct Pass {
    const qr_Scene *s;
    const qr_Solution *sol;
    qrB_Bvh bvh;
    double (*n)[3], *area;
    uint32_t *first, *ksub;
    int32_t *emit;
    double *cdf;
    size_t nemit;
    qrO_Light outside[QRO_MAX];  /* the sky and the sun (outside.c) */
    size_t noutside;
    int *kind;                /* per material: QRS_ kind */
    double (*kd)[3], (*ks)[3], *ns;
    double coplanar_t, coplanar_d;
    qrR_View view;
    Importance *imp;          /* per element, or NULL */
    int aa, shadow, gather, depth;
    float *samples;           /* (width aa) x (height aa) x 3 */
    uint64_t rays[3];         /* cast, by kind (RAY_) */
    pthread_mutex_t lock;
} Pass;

/* ---- Numbers ------------------------------------------------------------------ */

/* The d-th number of use for sample s of pixel p. */
static double number(uint64_t pixel, int s, int use, int d)
{
    return qrH_hashed(0x9e3779b97f4a7c15ull ^ (uint64_t)use, pixel * 4096 + (uint64_t)s, d);
}

/* Point k of n of a Hammersley set in [0,1)^2 turned by (o1, o2). */
static void hammersley(int k, int n, double o1, double o2, double *u, double *v)
{
    uint32_t b = (uint32_t)k;
    b = (b << 16) | (b >> 16);
    b = ((b & 0x55555555u) << 1) | ((b & 0xAAAAAAAAu) >> 1);
    b = ((b & 0x33333333u) << 2) | ((b & 0xCCCCCCCCu) >> 2);
    b = ((b & 0x0F0F0F0Fu) << 4) | ((b & 0xF0F0F0F0u) >> 4);
    b = ((b & 0x00FF00FFu) << 8) | ((b & 0xFF00FF00u) >> 8);
    *u = fmod((k + 0.5) / n + o1, 1.0);
    *v = fmod(b * 0x1p-32 + o2, 1.0);
}

/* ---- The scene ---------------------------------------------------------------- */

/* The rays this thread has cast, by kind: camera and specular, shadow,
   gather (summed into the pass's at the end of each part). */
enum { RAY_CAMERA, RAY_SHADOW, RAY_GATHER };
static _Thread_local uint64_t rays_cast[3];

/* The first hit from x along d before tmax, past hits in the plane of
   triangle skip (rounding, as in the walk's in_plane_of); a ray of kind. */
static int cast(const Pass *p, const double x[3], const double d[3], double tmax,
                int32_t skip, int kind, qrB_Hit *hit)
{
    rays_cast[kind]++;
    int found = qrB_intersect(&p->bvh, x, d, tmax, skip, hit);
    while (found && skip >= 0 && hit->t < p->coplanar_t &&
           qrW_in_plane(p->n[skip], p->n[hit->tri],
                        p->s->vertices[p->s->triangles[hit->tri].v[0]], x, p->coplanar_d))
        found = qrB_intersect_after(&p->bvh, x, d, hit->t, tmax, skip, hit);
    return found;
}

/* A material's map (Kd or Ke) at the hit: plain times the texture there. */
static void mapped(const Pass *p, int32_t t, const qr_TexMap *map, const double plain[3],
                   double b1, double b2, double out[3])
{
    double uv[3][2], at[2], tex[3] = {1, 1, 1};
    const qr_Texture *x = qrT_map(p->s, (size_t)t, map, uv);
    if (x) {
        qrT_at((const double(*)[2])uv, b1, b2, at);
        qrT_sample(x, map, at[0], at[1], tex);
    }
    for (int c = 0; c < 3; c++) out[c] = plain[c] * tex[c];
}

/* Le at a hit seen from direction d: the emission, on the front side. */
static void emission(const Pass *p, const qrB_Hit *h, const double d[3], double le[3])
{
    const qr_Material *m = &p->s->materials[p->s->triangles[h->tri].material];
    memset(le, 0, 3 * sizeof *le);
    if (qrU_dot3(d, p->n[h->tri]) < 0) mapped(p, h->tri, &m->ke_map, m->ke, h->b1, h->b2, le);
}

/* The solution's diffuse radiance without emission at a hit, L - Le of
   its element. */
static void diffuse_of(const Pass *p, const qrB_Hit *h, double out[3])
{
    const qr_Element *el = &p->sol->elements[p->first[h->tri] + qrE_local(p->ksub[h->tri],
                                                                        h->b1, h->b2)];
    for (int c = 0; c < 3; c++) out[c] = fmax(0, el->L[c] - el->le[c]);
}

/* ---- Light at a point ----------------------------------------------------------- */

/* A glossy lobe's sample of direction, and what the shadow rays at the
   same hit know of it (the balance heuristic between the two): the hit's
   element, its shadow rays, and the lobe's density there. */
typedef struct Lobe {
    size_t el;
    int ns;
    double density;
} Lobe;

static void radiance(const Pass *p, const double x[3], const double d[3], int32_t skip,
                     int depth, const Lobe *lobe, uint64_t pixel, int s, double out[3]);
static int gathered(const Pass *p, const double x[3], const double d[3], int32_t skip,
                    int depth, int via_specular, uint64_t pixel, int s, int k, double out[3],
                    qrB_Hit *first);

/* A specular reflection at hit h (x the point, n toward the side d came
   from): the new direction and the weight Ks (a glossy lobe's sample
   times (n + 2) / (n + 1) cos); 0 if none (diffuse, or below the
   surface). Its numbers: use 1 + k of (pixel, s), at depth. */
static int reflection(const Pass *p, const qrB_Hit *h, const double d[3], const double n[3],
                      int depth, uint64_t pixel, int s, int k, double dir[3], double w[3])
{
    int32_t m = p->s->triangles[h->tri].material;
    if (!p->kind[m]) return 0;
    qrW_Spec sp = {p->kind[m], p->ns[m], 0, 0, 0, 0};
    double cs = qrW_specular_dir(&sp, d, n, number(pixel, s, 1 + k, 2 * depth),
                                 number(pixel, s, 1 + k, 2 * depth + 1), dir);
    if (!(cs > 0)) return 0;
    double g = p->kind[m] == QRS_GLOSSY ? (p->ns[m] + 2) / (p->ns[m] + 1) * cs : 1;
    for (int c = 0; c < 3; c++) w[c] = p->ks[m][c] * g;
    return 1;
}

/* The normal at h on the side the ray along d came from, and the hit's
   point (moved inside the triangle as the walk's ray origins are). */
static void hit_frame(const Pass *p, const qrB_Hit *h, const double d[3], double n[3],
                      double y[3])
{
    const double *fn = p->n[h->tri];
    double sgn = qrU_dot3(d, fn) > 0 ? -1 : 1;
    for (int c = 0; c < 3; c++) n[c] = sgn * fn[c];
    qrW_ray_origin(p->s, h->tri, h->b1, h->b2, y);
}

/* The index in the emitter list of triangle t, or nemit if it is none. */
static size_t emitter_of(const Pass *p, int32_t t)
{
    size_t lo = 0, hi = p->nemit;
    while (lo < hi) {  /* the emitters in triangle order */
        size_t mid = (lo + hi) / 2;
        if (p->emit[mid] < t) lo = mid + 1; else hi = mid;
    }
    return lo < p->nemit && p->emit[lo] == t ? lo : p->nemit;
}

/* The probability that a shadow ray from element e chooses emitter k:
   p_k by power, or with the importance 1/2 p_k + 1/2 c_k / C. */
static double choice(const Pass *p, size_t e, size_t k)
{
    double pk = p->cdf[k] - (k ? p->cdf[k - 1] : 0);
    const Importance *im = p->imp ? &p->imp[e] : NULL;
    if (!im || !im->total) return pk;
    double c = 0;
    for (int i = 0; i < IMPORTANT; i++)
        if (im->count[i] && im->tri[i] == p->emit[k]) c = im->count[i];
    return 0.5 * pk + 0.5 * c / im->total;
}

/* The emitter a shadow ray from element e takes for the numbers pick and
   half (which half of the mixture). */
static size_t choose(const Pass *p, size_t e, double pick, double half)
{
    const Importance *im = p->imp ? &p->imp[e] : NULL;
    if (im && im->total && half >= 0.5) {
        double at = pick * im->total;
        for (int i = 0; i < IMPORTANT; i++) {
            if (im->count[i] && at < im->count[i]) return emitter_of(p, im->tri[i]);
            at -= im->count[i];
        }
    }
    size_t lo = 0, hi = p->nemit - 1;
    while (lo < hi) {  /* the first emitter whose cdf is above pick */
        size_t mid = (lo + hi) / 2;
        if (p->cdf[mid] > pick) hi = mid; else lo = mid + 1;
    }
    return lo;
}

/* The density, per solid angle, with which the shadow rays from element e
   choose a direction that meets triangle t at distance r, cosine cy there:
   choice / |A_t| r^2 / cy (0 if t is no emitter). */
static double light_density(const Pass *p, size_t e, int32_t t, double r, double cy)
{
    size_t k = emitter_of(p, t);
    if (k == p->nemit || !(cy > 0)) return 0;
    return choice(p, e, k) / p->area[t] * r * r / cy;
}

/* The same for emitter k of the list, known (a shadow ray's own). */
static double emitter_density(const Pass *p, size_t e, size_t k, double r, double cy)
{
    return choice(p, e, k) / p->area[p->emit[k]] * r * r / cy;
}

/* The element of hit h. */
static size_t element_of(const Pass *p, const qrB_Hit *h)
{
    return p->first[h->tri] + qrE_local(p->ksub[h->tri], h->b1, h->b2);
}

/* The rays a hit at depth gets: all of count at a camera ray's hit, a
   quarter as many at each specular bounce further (at least one): what a
   glossy surface reflects of a deeper hit is Ks of it, so a deeper hit's
   noise counts less (every surface of the conference room is glossy). */
static int rays_at(int count, int depth)
{
    int n = depth < 8 ? count >> (2 * depth) : 0;
    return n > 0 ? n : 1;
}

/* E_direct at x (normal n toward the viewer): S shadow rays, each to an
   emitter chosen by power and a uniform point on it, weighted against the
   gather rays by the balance heuristic (Veach 1997): S p_l / (S p_l + G
   p_g), p_g = cos_x / pi the gather rays' density. */
/* A glossy lobe about the mirror direction r: Ks (n + 2) / (2 pi) cos^n
   of the angle to r is its BRDF, (n + 1) / (2 pi) cos^n its sampling
   density (qrW_specular_dir). */
typedef struct Glossy {
    const double *r, *ks;
    double n;
} Glossy;

static double lobe_density(const Glossy *g, const double w[3])
{
    double ca = qrU_dot3(g->r, w);
    return ca > 0 ? (g->n + 1) / (2 * PI) * pow(ca, g->n) : 0;
}

/* The sun's irradiance at x (normal n) into e: S shadow rays toward the
   sun's disk, each w cos(w, s)-distributed over it as the walk's
   particles leave it (outside.c), so each gives E cos_x / cos(w, s) where
   it is unblocked; parallel light one ray, E cos_x. The sun is found by
   these rays only: a gather ray that escapes reads the sky alone, and a
   glossy lobe's highlight of the sun is left out. */
static void sunlight(const Pass *p, const double x[3], const double n[3], int32_t tri,
                     int depth, uint64_t pixel, int s, double e[3])
{
    for (size_t k = 0; k < p->noutside; k++) {
        const qrO_Light *o = &p->outside[k];
        if (!o->sun) continue;
        int rays = o->sin2 > 0 ? rays_at(p->shadow, depth) : 1;
        double o1 = number(pixel, s, 0x200000, depth), o2 = number(pixel, s, 0x200001, depth);
        for (int i = 0; i < rays; i++) {
            double u, v, w[3];
            hammersley(i, rays, o1, o2, &u, &v);
            qrW_cosine_dir(o->axis, u * o->sin2, v, w);
            double cx = qrU_dot3(n, w), cs = qrU_dot3(o->axis, w);
            qrB_Hit h;
            if (!(cx > 0 && cs > 0) || cast(p, x, w, INFINITY, tri, RAY_SHADOW, &h)) continue;
            for (int c = 0; c < 3; c++) e[c] += o->colour[c] * cx / cs / rays;
        }
    }
}

/* The sky's radiance along a ray that escaped in direction d into out:
   L_sky above the horizon of its pole, else 0 (the sun is sunlight's). */
static void skylight(const Pass *p, const double d[3], double out[3])
{
    memset(out, 0, 3 * sizeof *out);
    for (size_t k = 0; k < p->noutside; k++)
        if (!p->outside[k].sun && qrU_dot3(d, p->outside[k].axis) > 0)
            memcpy(out, p->outside[k].colour, 3 * sizeof *out);
}

static void direct(const Pass *p, const double x[3], const double n[3], int32_t tri,
                   size_t el, int depth, const Glossy *gl, uint64_t pixel, int s, double e[3],
                   double glossy[3])
{
    memset(glossy, 0, 3 * sizeof *glossy);
    double o1 = number(pixel, s, 0, 3 * depth + 2), o2 = number(pixel, s, 0, 3 * depth + 3),
           o3 = number(pixel, s, 0, 3 * depth + 4), o4 = number(pixel, s, 0, 3 * depth + 7);
    int ns = rays_at(p->shadow, depth), ng = rays_at(p->gather, depth);
    memset(e, 0, 3 * sizeof *e);
    sunlight(p, x, n, tri, depth, pixel, s, e);
    for (int k = 0; k < ns && p->nemit > 0; k++) {
        double u, v, y[3], w[3];
        hammersley(k, ns, o1, o2, &u, &v);
        /* The emitter by further coordinates, the radical inverses of k in
           bases 3 and 5 (taken from u, the choice would give each emitter
           a band of u). */
        double pick = fmod(o3 + qr_radical_inverse(3, (uint64_t)k), 1.0),
               half = fmod(o4 + qr_radical_inverse(5, (uint64_t)k), 1.0);
        size_t ke = choose(p, el, pick, half);
        int32_t t = p->emit[ke];
        double su = sqrt(u);
        qrW_ray_origin(p->s, t, su * (1 - v), su * v, y);
        for (int c = 0; c < 3; c++) w[c] = y[c] - x[c];
        double r = sqrt(qrU_dot3(w, w));
        for (int c = 0; c < 3; c++) w[c] /= r;
        double cx = qrU_dot3(n, w), cy = -qrU_dot3(p->n[t], w);
        if (!(cx > 0 && cy > 0)) continue;
        qrB_Hit h;
        if (cast(p, x, w, r * (1 - 1e-9), tri, RAY_SHADOW, &h) && h.tri != t) continue;  /* blocked */
        const qr_Material *m = &p->s->materials[p->s->triangles[t].material];
        double le[3], pl = emitter_density(p, el, ke, r, cy), pg = cx / PI;
        mapped(p, t, &m->ke_map, m->ke, su * (1 - v), su * v, le);
        double f = cx / pl * (ns * pl / (ns * pl + ng * pg)) / ns;
        for (int c = 0; c < 3; c++) e[c] += le[c] * f;
        double ps = gl ? lobe_density(gl, w) : 0;
        if (ps > 0) {  /* the lobe's highlight of this light, against its one sample */
            double fg = (gl->n + 2) / (gl->n + 1) * ps * cx / pl * (ns * pl / (ns * pl + ps)) / ns;
            for (int c = 0; c < 3; c++) glossy[c] += le[c] * gl->ks[c] * fg;
        }
    }
}

/* E_indirect at x, and the gather rays' share of E_direct: G cosine-
   distributed rays, pi times the mean of what they read (gathered); the
   emission of a first hit weighted as direct()'s counterpart. */
static void indirect(const Pass *p, const double x[3], const double n[3], int32_t tri,
                     size_t el, int depth, uint64_t pixel, int s, double e[3])
{
    double o1 = number(pixel, s, 0, 3 * depth + 5), o2 = number(pixel, s, 0, 3 * depth + 6);
    int ns = rays_at(p->shadow, depth), ng = rays_at(p->gather, depth);
    memset(e, 0, 3 * sizeof *e);
    for (int k = 0; k < ng; k++) {
        double u, v, dir[3], in[3];
        hammersley(k, ng, o1, o2, &u, &v);
        qrW_cosine_dir(n, u, v, dir);
        qrB_Hit h;
        int hit = gathered(p, x, dir, tri, depth, 0, pixel, s, k, in, &h);
        for (int c = 0; c < 3; c++) e[c] += PI * in[c] / ng;
        if (!hit || !(qrU_dot3(dir, p->n[h.tri]) < 0)) continue;
        double le[3], pl = light_density(p, el, h.tri, h.t, -qrU_dot3(dir, p->n[h.tri]));
        double pg = qrU_dot3(n, dir) / PI;
        emission(p, &h, dir, le);
        double wg = ng * pg / (ns * pl + ng * pg);
        for (int c = 0; c < 3; c++) e[c] += PI * le[c] * wg / ng;
    }
}

/* What a gather ray from x along d reads at its hit y: the solution's
   L - Le there, the emission too if it came by a mirror (no shadow ray's),
   and, where y is specular, what its reflection brings, to the depth
   limit. 1 and the hit in *first (if not NULL), or 0 if it met nothing. */
static int gathered(const Pass *p, const double x[3], const double d[3], int32_t skip,
                    int depth, int via_specular, uint64_t pixel, int s, int k, double out[3],
                    qrB_Hit *first)
{
    qrB_Hit h;
    double n[3], y[3], dir[3], w[3], more[3];
    if (!cast(p, x, d, INFINITY, skip, RAY_GATHER, &h)) {
        skylight(p, d, out);
        return 0;
    }
    if (first) *first = h;
    diffuse_of(p, &h, out);
    if (via_specular) {
        double le[3];
        emission(p, &h, d, le);
        for (int c = 0; c < 3; c++) out[c] += le[c];
    }
    hit_frame(p, &h, d, n, y);
    if (depth + 1 >= p->depth || !reflection(p, &h, d, n, depth + 1, pixel, s, k + 1, dir, w))
        return 1;
    /* Past a mirror the emission counts; past a glossy lobe not: a lamp
       found by chance through a lobe is a bright speckle (every surface of
       the conference room is glossy), so a glossy caustic is left out. */
    int mirror = p->kind[p->s->triangles[h.tri].material] == QRS_MIRROR;
    /* Russian roulette where little would come back (a reflection of
       under 1/4): on with probability q = max Ks, the weight over q, so
       unbiased; a gather ray then costs 1 / (1 - q) casts, not depth. */
    double q = fmax(w[0], fmax(w[1], w[2]));
    if (q < 0.25) {
        if (!(number(pixel, s, 0x100000 + k, depth) < q)) return 1;
        for (int c = 0; c < 3; c++) w[c] /= q;
    }
    gathered(p, y, dir, h.tri, depth + 1, mirror, pixel, s, k, more, NULL);
    for (int c = 0; c < 3; c++) out[c] += w[c] * more[c];
    return 1;
}

/* The radiance arriving at x from direction d (the ray x + t d), at
   depth (0: a camera ray): the hit's emission, its specular reflection
   traced, and rho / pi times its irradiance. Past the depth limit the
   solution's diffuse value (the specular light beyond it left out). */
static void radiance(const Pass *p, const double x[3], const double d[3], int32_t skip,
                     int depth, const Lobe *lobe, uint64_t pixel, int s, double out[3])
{
    qrB_Hit h;
    if (!cast(p, x, d, INFINITY, skip, RAY_CAMERA, &h)) {
        skylight(p, d, out);
        return;
    }
    double n[3], y[3], le[3], ed[3], ei[3], rho[3], dir[3], w[3], sp[3] = {0, 0, 0}, gd[3];
    hit_frame(p, &h, d, n, y);
    emission(p, &h, d, le);
    if (lobe) {  /* found by a lobe's sample: weighted against the shadow rays */
        double pl = light_density(p, lobe->el, h.tri, h.t, -qrU_dot3(d, p->n[h.tri]));
        for (int c = 0; c < 3; c++) le[c] *= lobe->density / (lobe->ns * pl + lobe->density);
    }
    if (depth >= p->depth) {
        diffuse_of(p, &h, ed);
        for (int c = 0; c < 3; c++) out[c] = le[c] + ed[c];
        return;
    }
    int32_t m = p->s->triangles[h.tri].material;
    size_t el = element_of(p, &h);
    double r[3], dn = qrU_dot3(d, n);
    for (int c = 0; c < 3; c++) r[c] = d[c] - 2 * dn * n[c];  /* the mirror direction */
    Glossy gl = {r, p->ks[m], p->ns[m]};
    int glossy = p->kind[m] == QRS_GLOSSY;
    if (reflection(p, &h, d, n, depth, pixel, s, 0, dir, w)) {
        Lobe lb = {el, rays_at(p->shadow, depth), lobe_density(&gl, dir)};
        radiance(p, y, dir, h.tri, depth + 1, glossy ? &lb : NULL, pixel, s, sp);
        for (int c = 0; c < 3; c++) sp[c] *= w[c];
    }
    mapped(p, h.tri, &p->s->materials[m].kd_map, p->kd[m], h.b1, h.b2, rho);
    direct(p, y, n, h.tri, el, depth, glossy ? &gl : NULL, pixel, s, ed, gd);
    indirect(p, y, n, h.tri, el, depth, pixel, s, ei);
    for (int c = 0; c < 3; c++)
        out[c] = le[c] + sp[c] + gd[c] + rho[c] / PI * (ed[c] + ei[c]);
}

/* ---- The picture -------------------------------------------------------------- */

/* Samples a .. b-1, row by row of the (width aa) x (height aa) frame. */
static void trace_samples(void *ud, size_t a, size_t b)
{
    Pass *p = ud;
    memset(rays_cast, 0, sizeof rays_cast);
    int W = p->view.width, aa = p->aa;
    for (size_t i = a; i < b; i++) {
            size_t row = i / (size_t)(W * aa);
            int col = (int)(i % (size_t)(W * aa));
            int px = col / aa, py = (int)row / aa, s = (int)(row % (size_t)aa) * aa + col % aa;
            uint64_t pixel = (uint64_t)py * (uint64_t)W + (uint64_t)px;
            /* aa 1: the pixel's centre; else a hashed point in each stratum */
            double sx = col + (aa > 1 ? number(pixel, s, 0, 0) : 0.5),
                   sy = (double)row + (aa > 1 ? number(pixel, s, 0, 1) : 0.5);
            double d[3], L[3];
            double fx = (sx - 0.5 * W * aa) / (p->view.scale * aa),
                   fy = (0.5 * p->view.height * aa - sy) / (p->view.scale * aa);
            for (int k = 0; k < 3; k++)
                d[k] = p->view.f[k] + fx * p->view.r[k] + fy * p->view.u[k];
            qrU_normalize3(d);
            radiance(p, p->view.eye, d, -1, 0, NULL, pixel, s, L);
            float *o = &p->samples[3 * i];
            for (int c = 0; c < 3; c++) o[c] = (float)L[c];
    }
    pthread_mutex_lock(&p->lock);
    for (int k = 0; k < 3; k++) p->rays[k] += rays_cast[k];
    pthread_mutex_unlock(&p->lock);
}

/* Per triangle its first element and K (rows of one triangle are
   contiguous, K * K of them); the emitters by power; the materials'
   specular parts. */
static int pass_init(Pass *p, const qr_Scene *s, const qr_Solution *sol,
                     const qr_Options *walk, qr_Error *err)
{
    size_t nt = s->ntriangles;
    int outside = sol->emitted_sky[0] + sol->emitted_sky[1] + sol->emitted_sky[2] > 0 ||
                  sol->emitted_sun[0] + sol->emitted_sun[1] + sol->emitted_sun[2] > 0;
    if (outside && !walk)
        return qrU_error(err, QR_EINPUT, "%s: the solution is lit by the sky or the sun: the "
                         "final pass needs the solve's options (qr_RenderOptions.walk)", s->name);
    if (outside) {
        double lo[3], hi[3];
        qrS_bounds(s, lo, hi);
        p->noutside = qrO_lights(&walk->outside, lo, hi, p->outside);
    }
    p->n = QR_MALLOC((nt + 1) * sizeof *p->n);
    p->area = QR_MALLOC((nt + 1) * sizeof *p->area);
    p->first = qrU_calloc(nt + 1, sizeof *p->first);
    p->ksub = qrU_calloc(nt + 1, sizeof *p->ksub);
    p->emit = QR_MALLOC((nt + 1) * sizeof *p->emit);
    p->cdf = QR_MALLOC((nt + 1) * sizeof *p->cdf);
    p->kind = qrU_calloc(s->nmaterials + 1, sizeof *p->kind);
    p->kd = QR_MALLOC((s->nmaterials + 1) * sizeof *p->kd);
    p->ks = QR_MALLOC((s->nmaterials + 1) * sizeof *p->ks);
    p->ns = QR_MALLOC((s->nmaterials + 1) * sizeof *p->ns);
    if (!p->n || !p->area || !p->first || !p->ksub || !p->emit || !p->cdf || !p->kind ||
        !p->kd || !p->ks || !p->ns)
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    for (size_t e = 0; e < sol->nelements; e++) {
        size_t t = (size_t)sol->elements[e].tri;
        if (t >= nt) return qrU_error(err, QR_EINPUT, "%s: not this solution's scene", s->name);
        if (!p->ksub[t]++) p->first[t] = (uint32_t)e;
    }
    for (size_t t = 0; t < nt; t++) {
        uint32_t count = p->ksub[t], K = (uint32_t)(sqrt((double)count) + 0.5);
        if (K * K != count) return qrU_error(err, QR_EINPUT, "%s: not this solution's scene", s->name);
        p->ksub[t] = K;
    }
    double total = 0;
    for (size_t t = 0; t < nt; t++) {
        const double *v0 = s->vertices[s->triangles[t].v[0]], *v1 = s->vertices[s->triangles[t].v[1]],
                     *v2 = s->vertices[s->triangles[t].v[2]];
        p->area[t] = qrU_unit_normal(v0, v1, v2, p->n[t]) / 2;
        const qr_Material *m = &s->materials[s->triangles[t].material];
        double le[3];
        qrT_element_mean(s, t, &m->ke_map, m->ke, 1, 0, le);
        double power = p->area[t] * (le[0] + le[1] + le[2]) / 3;
        if (p->area[t] > 0 && power > 0) {
            total += power;
            p->emit[p->nemit] = (int32_t)t;
            p->cdf[p->nemit++] = total;
        }
    }
    if (!p->nemit && !p->noutside)
        return qrU_error(err, QR_EINPUT, "%s: the scene has no light", s->name);
    for (size_t k = 0; k < p->nemit; k++) p->cdf[k] /= total;
    if (p->nemit) p->cdf[p->nemit - 1] = 1;
    for (size_t m = 0; m < s->nmaterials; m++) {
        double lobe, scale;
        const qr_Material *mt = &s->materials[m];
        p->kind[m] = qrS_specular(mt, &lobe, &scale);
        if (p->kind[m] == QRS_DIFFUSE) scale = 1;
        for (int c = 0; c < 3; c++) {
            p->kd[m][c] = mt->kd[c] * scale;
            p->ks[m][c] = p->kind[m] ? mt->ks[c] * scale : 0;
        }
        p->ns[m] = mt->ns > 0 ? mt->ns : 0;
    }
    return QR_OK;
}

/* The importance from the solve's particle cloud: at every first hit, the
   path's emitter counted at the element hit (Importance). */
typedef struct Cloud {
    Pass *p;
    int32_t from;  /* the current path's emitter triangle */
} Cloud;

static void on_particle(void *ud, const qr_PathEvent *ev)
{
    Cloud *c = ud;
    if (ev->kind == QR_PATH_START) c->from = ev->tri;
    if (ev->kind != QR_PATH_HIT || ev->segment != 0 || c->from < 0) return;  /* < 0: sky, sun */
    Importance *im = &c->p->imp[ev->element];
    for (int i = 0; i < IMPORTANT; i++)
        if (!im->count[i] || im->tri[i] == c->from) {
            im->tri[i] = c->from;
            im->count[i]++;
            im->total++;
            return;
        }
}

static int importance(Pass *p, const qr_Scene *s, const qr_Options *walk, qr_Error *err)
{
    qr_Options o = *walk;
    o.progress = NULL;
    o.preview = NULL;
    o.parts = 0;
    o.combine = NULL;
    if (!(p->imp = qrU_calloc(p->sol->nelements + 1, sizeof *p->imp)))
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    Cloud c = {p, -1};
    uint64_t n = o.paths < (1u << 17) ? o.paths : (1u << 17);
    return qr_trace_paths(s, &o, 0, n, on_particle, &c, err);
}

static void pass_free(Pass *p)
{
    pthread_mutex_destroy(&p->lock);
    QR_FREE(p->imp);
    qrB_free(&p->bvh);
    QR_FREE(p->n);
    QR_FREE(p->area);
    QR_FREE(p->first);
    QR_FREE(p->ksub);
    QR_FREE(p->emit);
    QR_FREE(p->cdf);
    QR_FREE(p->kind);
    QR_FREE(p->kd);
    QR_FREE(p->ks);
    QR_FREE(p->ns);
    QR_FREE(p->samples);
}

int qr_render_trace(qr_Image **out, const qr_Solution *sol, const qr_Scene *scene,
                    const qr_RenderOptions *opt, qr_Error *err)
{
    Pass p;
    memset(&p, 0, sizeof p);
    pthread_mutex_init(&p.lock, NULL);
    *out = NULL;
    qr_RenderOptions checked = *opt;
    int rc = qr_render_check(&checked, err);
    if (rc != QR_OK) return rc;
    if (opt->camera.width < 1 || opt->camera.height < 1)
        return qrU_error(err, QR_EINPUT, "the final pass needs a camera (its width and height)");
    p.s = scene;
    p.sol = sol;
    p.aa = opt->aa < 1 ? 1 : opt->aa;
    p.shadow = opt->shadow_rays > 0 ? opt->shadow_rays : 16;
    p.gather = opt->gather_rays > 0 ? opt->gather_rays : 16;
    p.depth = opt->trace_depth > 0 ? opt->trace_depth : 8;
    if (qrR_view_init(&p.view, &opt->camera, 0) != 0)
        return qrU_error(err, QR_EINPUT, "the camera is degenerate");
    if ((rc = pass_init(&p, scene, sol, opt->walk, err)) != QR_OK ||
        (opt->walk && (rc = importance(&p, scene, opt->walk, err)) != QR_OK) ||
        (rc = qrB_build_threads(&p.bvh, scene, opt->threads, err)) != QR_OK) {
        pass_free(&p);
        return rc;
    }
    p.coplanar_t = ldexp(p.bvh.big, -12);
    p.coplanar_d = ldexp(p.bvh.big, -40);
    size_t W = (size_t)opt->camera.width * (size_t)p.aa, H = (size_t)opt->camera.height * (size_t)p.aa;
    p.samples = QR_MALLOC(3 * W * H * sizeof *p.samples + 1);
    qr_Image *img = qrU_calloc(1, sizeof *img);
    if (img) img->rgb = QR_MALLOC(3 * (size_t)opt->camera.width * (size_t)opt->camera.height *
                                  sizeof *img->rgb + 1);
    if (!p.samples || !img || !img->rgb) {
        qr_image_free(img);
        pass_free(&p);
        return qrU_error(err, QR_ENOMEM, "out of memory tracing %zux%zu samples", W, H);
    }
    double t0 = qrU_seconds();
    qrU_parallel(opt->threads > 0 ? opt->threads : qrU_cpus(), W * H, trace_samples, &p);
    img->seconds = qrU_seconds() - t0;
    memcpy(img->rays, p.rays, sizeof img->rays);
    qrR_Raster r = {(int)W, (int)H, p.samples, NULL, NULL};
    img->width = opt->camera.width;
    img->height = opt->camera.height;
    qrR_resolve(&r, p.aa, opt, img);
    pass_free(&p);
    *out = img;
    return QR_OK;
}
