/* walk.c - the quasi-random walk of [Kel96] 3.1, one path at a time:
   the scene quantities of ALGORITHM.md section 2 (areas, rho_bar, the
   emitters' distribution p_k), the paper's scheduler (ALGORITHM.md section
   4), and the path itself (ALGORITHM.md sections 3 and 4): v_0 chooses the
   emitter, (u, v_1) the
   start point, (v_2, v_3) the first direction; the particle starts with
   w = P_k / (p_k N), deposits w on every element it hits and is attenuated
   by rho / rho_bar at each reflection (3.3) instead of being killed. The
   walk carries N w = P_k / p_k, and qmcrad.c divides the sums by N once:
   so a path's deposits do not depend on N (docs/NUMERICS.md).

   Departure (docs/NUMERICS.md, "Departures"): that is the paper's walk,
   QR_WALK_PAPER. The default, QR_WALK_ABSORB, keeps the paper's way of
   deciding by the index but with each surface's own survival rate q =
   max_c rho_c instead of rho_bar: path i goes on past the surfaces hit
   while i + 1/2 < N q_1 ... q_l, attenuated by rho / q <= 1, so it
   reaches light that needs many bounces and its power stays bounded.

   Invariant: path i is a pure function of (scene, N, i), and N decides
   only where it stops: at a larger N it goes on from there, the same path
   with the further numbers of its vector (a continuation, qmcrad.c). Its
   numbers come
   from the Halton vector of index i (or from the i-th block of the drand48
   stream), never from state left by other paths, so any range of indices
   traced alone deposits the same powers. A qrW_Walk is read-only while
   tracing: the threads of qmcrad.c share one. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "qr_internal.h"

#define PI 3.14159265358979323846

_Static_assert(sizeof(qrW_Face) == 32, "a face is one aligned 32-byte record");

/* ---- Scene quantities (ALGORITHM.md section 2) --------------------------- */

static double mean3(const double v[3])
{
    return (v[0] + v[1] + v[2]) / 3;  /* s(.), the scalar of an RGB value */
}

/* The area of triangle t and its unit front normal n. */
static double tri_normal(const qr_Scene *s, const qr_Triangle *t, double n[3])
{
    return qrU_unit_normal(s->vertices[t->v[0]], s->vertices[t->v[1]],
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

void qrW_free(qrW_Walk *w)
{
    qrB_free(&w->bvh);
    qrH_table_free(&w->halton);
    QR_FREE(w->area);
    qrU_aligned_free(w->face);
    QR_FREE(w->atten);
    QR_FREE(w->surv);
    QR_FREE(w->emit);
    QR_FREE(w->cdf);
    QR_FREE(w->guide.cell);
    QR_FREE(w->w0);
    QR_FREE(w->eframe);
    QR_FREE(w->textured);
    QR_FREE(w->tex_hi);
    QR_FREE(w->spec);
    QR_FREE(w->scaled.materials);
    QR_FREE(w->ele);
    QR_FREE(w->etex);
    QR_FREE(w->el_rho);
    QR_FREE(w->el_le);
    memset(w, 0, sizeof *w);
}

/* The per-triangle and per-material arrays (one more than needed, so that
   an empty scene allocates too); the emitters' with room for the outside
   lights. */
static int walk_alloc(qrW_Walk *w, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    size_t nt = s->ntriangles + 1;
    w->area = QR_MALLOC(nt * sizeof *w->area);
    w->face = qrU_aligned_alloc(sizeof *w->face, nt * sizeof *w->face);
    w->atten = QR_MALLOC((s->nmaterials + 1) * sizeof *w->atten);
    w->surv = QR_MALLOC((s->nmaterials + 1) * sizeof *w->surv);
    w->emit = QR_MALLOC((nt + QRO_MAX) * sizeof *w->emit);
    w->cdf = QR_MALLOC((nt + QRO_MAX) * sizeof *w->cdf);
    w->w0 = QR_MALLOC((nt + QRO_MAX) * sizeof *w->w0);
    w->ele = QR_MALLOC((nt + QRO_MAX) * sizeof *w->ele);
    w->etex = QR_MALLOC((nt + QRO_MAX) * sizeof *w->etex);
    w->textured = qrU_calloc(s->nmaterials + 1, 1);
    if (!w->area || !w->face || !w->atten || !w->surv || !w->emit || !w->cdf ||
        !w->w0 || !w->ele || !w->etex || !w->textured)
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    return QR_OK;
}

/* Emission is computed in units of 2^ke_exp, the power of two at or just
   above the brightest Ke, so that Ke = 1e300 and Ke = 1e-300 are walked
   as Ke near 1: the scaling is exact, so for every other Ke the numbers
   are the same bits as unscaled, and the results are scaled back by
   2^ke_exp, exactly, in qmcrad.c. */
static void ke_scaled(const qrW_Walk *w, const double ke[3], double out[3])
{
    for (int c = 0; c < 3; c++) out[c] = ldexp(ke[c], -w->ke_exp);
}

/* Each texture's greatest texel per channel, once (qrT_range reads every
   texel: per triangle it would be triangles times texels). */
static int walk_texels(qrW_Walk *w, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    w->tex_hi = QR_MALLOC((s->ntextures + 1) * sizeof *w->tex_hi);
    if (!w->tex_hi) return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    for (size_t t = 0; t < s->ntextures; t++) {
        double lo[3];
        qrT_range(&s->textures[t], lo, w->tex_hi[t]);
    }
    return QR_OK;
}

/* The greatest texel of texture tex of the scene into hi; 1s if NULL. */
static void texel_max(const qrW_Walk *w, const qr_Texture *tex, double hi[3])
{
    for (int c = 0; c < 3; c++)
        hi[c] = tex ? w->tex_hi[tex - w->scene->textures][c] : 1;
}

static int ke_exponent(const qrW_Walk *w)
{
    const qr_Scene *s = w->scene;
    double m = 0;
    int e = 0;
    for (size_t k = 0; k < s->nmaterials; k++) {
        const qr_Material *mt = &s->materials[k];
        double hi[3];
        texel_max(w, mt->ke_map.texture ? &s->textures[mt->ke_map.texture - 1] : NULL, hi);
        for (int c = 0; c < 3; c++) m = fmax(m, mt->ke[c] * hi[c]);
    }
    for (int c = 0; c < 3; c++)
        m = fmax(m, fmax(w->opt->outside.sky[c], w->opt->outside.sun[c]));
    if (m > 0) frexp(m, &e);
    return e;
}

/* Each material's survival rate q and the factor rho / q of the power
   (qr_Walk): the paper's q = rho_bar everywhere, so the factor is (3.3);
   the absorbing walk's q = max_c rho_c, so the factor is at most 1. A
   textured material's hold where a triangle has no texture coordinates;
   elsewhere they are computed at each hit from rho(x) (texture_at). */
static void walk_survival(qrW_Walk *w)
{
    const qr_Scene *s = w->scene;
    for (size_t m = 0; m < s->nmaterials; m++) {
        const double *kd = s->materials[m].kd;
        double q = w->absorb ? fmax(kd[0], fmax(kd[1], kd[2])) : w->rho_bar;
        w->surv[m] = q;
        for (int c = 0; c < 3; c++) w->atten[m][c] = q > 0 ? kd[c] / q : 0;
        w->textured[m] = s->materials[m].kd_map.texture != 0;
    }
}

/* The greatest reflectance triangle t can have, per channel: Kd, or Kd
   times the greatest texel of its texture. */
static void rho_max(const qrW_Walk *w, size_t t, double r[3])
{
    const qr_Material *m = &w->scene->materials[w->scene->triangles[t].material];
    double uv[3][2], hi[3];
    texel_max(w, qrT_map(w->scene, t, &m->kd_map, uv), hi);
    for (int c = 0; c < 3; c++) r[c] = m->kd[c] * hi[c];
}

/* growth, the largest q (rho_c / q)^2 a reflection on a triangle of
   non-zero area can have (qr_Solution.growth); *qmax, the largest survival
   rate, and *gmax, the largest factor rho_c / q, over all triangles. */
static void walk_extremes(qrW_Walk *w, double *qmax, double *gmax)
{
    w->growth = 0;
    *qmax = 0;
    *gmax = 1;
    for (size_t t = 0; t < w->scene->ntriangles; t++) {
        double r[3];
        rho_max(w, t, r);
        double q = w->absorb ? fmax(r[0], fmax(r[1], r[2])) : w->rho_bar;
        const qrW_Spec *sp = w->spec ? &w->spec[w->scene->triangles[t].material] : NULL;
        if (sp && sp->kind) {
            /* Specular factors are at most 1; the diffuse branch's rho' /
               q (absorbing: rho / max Kd, q the surface's) or rho' /
               rho_bar. */
            for (int c = 0; c < 3; c++)
                r[c] = sp->max_kd > 0 ? (w->absorb ? r[c] / sp->max_kd * sp->q
                                                    : r[c] / (1 - sp->ps)) : 0;
            if (w->absorb) q = sp->q;
        }
        *qmax = fmax(*qmax, q);
        for (int c = 0; c < 3 && q > 0; c++) {
            *gmax = fmax(*gmax, r[c] / q);
            if (w->area[t] > 0) w->growth = fmax(w->growth, q * (r[c] / q) * (r[c] / q));
        }
    }
}

/* The mean over triangle t of its material's Kd (emitter 0) or Ke (1)
   with the texture on it: the plain value where there is none. */
static void tri_mean(const qrW_Walk *w, size_t t, int emitter, double out[3])
{
    const qr_Material *m = &w->scene->materials[w->scene->triangles[t].material];
    qrT_element_mean(w->scene, t, emitter ? &m->ke_map : &m->kd_map,
                     emitter ? m->ke : m->kd, 1, 0, out);
}

/* The sky and the sun (outside.c) after the faces as emitters k = nfaces
   ..., for the scene's box lo .. hi: their cdf weight Phi / pi in units of
   2^ke_exp, the faces' |A_k| s(Le_k) (a face's Phi is pi A Le), added to
   *emitted, and the most of it in a channel to *brightest; emit[k] -1, no
   triangle. */
static void walk_outside(qrW_Walk *w, const double lo[3], const double hi[3],
                         double *emitted, double *brightest)
{
    if (!qrO_any(&w->opt->outside) || w->scene->ntriangles == 0) return;
    qrO_Light l[QRO_MAX];
    size_t n = qrO_lights(&w->opt->outside, lo, hi, l);
    for (size_t k = 0; k < n; k++) {
        double c[3];
        ke_scaled(w, l[k].colour, c);
        if (!(mean3(c) > 0)) continue;  /* 0, or below 2^ke_exp's range */
        *emitted += l[k].gain / PI * mean3(c);
        *brightest += l[k].gain / PI * fmax(c[0], fmax(c[1], c[2]));
        memcpy(w->ele[w->nemit], c, sizeof c);
        w->emit[w->nemit] = -1;
        w->cdf[w->nemit++] = *emitted;
        w->outside[w->noutside++] = l[k];
    }
}

/* The threads of the set-up's costly loops: the solve's. */
static int walk_threads(const qrW_Walk *w)
{
    return w->opt->threads > 0 ? w->opt->threads : qrU_cpus();
}

/* Every triangle's mean Kd and Le (tri_mean), into v[t][0], v[t][1]: one
   triangle's own, so on any threads the same numbers. */
typedef struct Means {
    const qrW_Walk *w;
    double (*v)[2][3];
} Means;

static void tri_means(void *ud, size_t t)
{
    Means *m = ud;
    tri_mean(m->w, t, 0, m->v[t][0]);
    tri_mean(m->w, t, 1, m->v[t][1]);
}

/* Areas and normals; rho_bar = sum |A_k| s(rho_k) / sum |A_k|, area-
   weighted, rho_k a textured triangle's mean reflectance, and the
   survival rates (walk_survival); the emitters, with the cumulative sum
   of |A_k| s(Le_k) in cdf (normalized by walk_emitters), Le_k the mean
   over the triangle, their total in *emitted. */
static int walk_reflectance(qrW_Walk *w, double *emitted, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    size_t nt = s->ntriangles, ndegenerate = 0;
    double total = 0, reflect = 0, brightest = 0, lo[3], hi[3];
    qrS_bounds(s, lo, hi);
    *emitted = 0;
    Means means = {w, NULL};
    if (s->ntextures > 0) {  /* textured means are the work: on threads first */
        if (!(means.v = QR_MALLOC((nt + 1) * sizeof *means.v)))
            return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
        qrU_parallel_each(walk_threads(w), nt, tri_means, &means);
    }
    for (size_t i = 0; i < nt; i++) {
        double ke[3], kd[3], le[3];
        if (means.v) {
            memcpy(kd, means.v[i][0], sizeof kd);
            memcpy(le, means.v[i][1], sizeof le);
        } else {
            tri_mean(w, i, 0, kd);
            tri_mean(w, i, 1, le);
        }
        const qrW_Spec *sp = w->spec ? &w->spec[s->triangles[i].material] : NULL;
        if (sp && sp->kind)  /* the diffuse branch's rho' = rho / (1 - ps) */
            for (int c = 0; c < 3; c++) kd[c] = sp->ps < 1 ? kd[c] / (1 - sp->ps) : 0;
        ke_scaled(w, le, ke);
        w->area[i] = tri_normal(s, &s->triangles[i], w->face[i].n);
        ndegenerate += w->area[i] == 0;
        total += w->area[i];
        reflect += w->area[i] * mean3(kd);
        if (w->area[i] > 0 && mean3(ke) > 0) {
            *emitted += w->area[i] * mean3(ke);
            brightest += w->area[i] * fmax(ke[0], fmax(ke[1], ke[2]));
            memcpy(w->ele[w->nemit], ke, sizeof ke);
            w->emit[w->nemit] = (int32_t)i;
            w->cdf[w->nemit++] = *emitted;
        }
    }
    QR_FREE(means.v);
    w->nfaces = w->nemit;
    walk_outside(w, lo, hi, emitted, &brightest);
    double extent = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
    if (nt > 0 && !(extent >= QR_MIN_EXTENT))
        return qrU_error(err, QR_EINPUT, "%s: the scene is %g across, below "
                         "%g: too small for the ray caster's float boxes; "
                         "scale it up", s->name, nt ? extent : 0.0,
                         QR_MIN_EXTENT);
    if (!isfinite(ldexp(PI * brightest, w->ke_exp)))
        return qrU_error(err, QR_EINPUT, "%s: the emitted power (pi A Ke "
                         "summed, and the sky's and the sun's) is beyond a "
                         "double's range: Ke (or --sky, --sun-irradiance) too "
                         "large for the scene's size", s->name);
    if (nt == 0 || ndegenerate == nt)
        return qrU_error(err, QR_EINPUT, nt ? "%s: all %zu triangles have zero "
                         "area" : "%s: the scene has no triangles", s->name, nt);
    if (w->nemit == 0)
        return qrU_error(err, QR_EINPUT,
                         "%s: the scene has no light: no face of non-zero area "
                         "has a material with Ke > 0, and there is no sky or "
                         "sun", s->name);
    w->rho_bar = total > 0 ? reflect / total : 0;
    if (w->rho_bar >= 1 && !w->absorb)
        return qrU_error(err, QR_EINPUT,
                         "%s: every surface reflects all light (Kd = 1): the "
                         "paper's scheduler needs rho_bar < 1 (the absorbing "
                         "walk, --walk absorb, does not)", s->name);
    walk_survival(w);
    return QR_OK;
}

/* p_k = |A_k| s(Le_k) / sum, as the cumulative P(k) with its guide table;
   N w_0 = P_k / p_k = pi sum Le_k / s(Le_k) (the 1/N is qmcrad.c's, at
   the end; for the sky and the sun, Le_k their colour); each emitter's
   frame (about the sky's pole, toward the sun). */
static int walk_emitters(qrW_Walk *w, double emitted, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    for (size_t k = 0; k < w->nemit; k++) {
        const double *le = w->ele[k];
        w->etex[k] = 0;
        if (k < w->nfaces) {
            const qr_Material *m = &s->materials[s->triangles[w->emit[k]].material];
            double uv[3][2];
            w->etex[k] = qrT_map(s, (size_t)w->emit[k], &m->ke_map, uv) != NULL;
        }
        w->cdf[k] /= emitted;
        for (int c = 0; c < 3; c++)
            w->w0[k][c] = PI * emitted * le[c] / mean3(le);
    }
    w->cdf[w->nemit - 1] = 1;
    w->eframe = QR_MALLOC(w->nemit * sizeof *w->eframe);
    if (!w->eframe || qrW_guide_init(&w->guide, w->cdf, w->nemit) != QR_OK)
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    for (size_t k = 0; k < w->nemit; k++)
        frame_of(k < w->nfaces ? w->face[w->emit[k]].n : w->outside[k - w->nfaces].axis,
                 w->eframe[k][0], w->eframe[k][1]);
    return QR_OK;
}

/* Triangle t's elements' means into el_rho, el_le (their own rows). */
static void element_means(void *ud, size_t t)
{
    qrW_Walk *w = ud;
    const qr_Scene *s = w->scene;
    const qr_Material *m = &s->materials[s->triangles[t].material];
    uint32_t K = w->face[t].ksub;
    for (size_t e = 0; e < (size_t)K * K; e++) {
        size_t at = w->face[t].first + e;
        qrT_element_mean(s, t, &m->kd_map, m->kd, K, e, w->el_rho[at]);
        qrT_element_mean(s, t, &m->ke_map, m->ke, K, e, w->el_le[at]);
    }
}

/* Where a triangle is textured, its elements' mean rho and Le (the table's
   rho and le columns, and (3.4)'s): each the mean over the element's own
   part of the uv triangle (qrT_element_mean). */
static int walk_element_means(qrW_Walk *w, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    int any = 0;
    for (size_t t = 0; t < s->ntriangles && !any; t++) {
        const qr_Material *m = &s->materials[s->triangles[t].material];
        double uv[3][2];
        any = qrT_map(s, t, &m->kd_map, uv) || qrT_map(s, t, &m->ke_map, uv);
    }
    if (!any) return QR_OK;
    w->el_rho = QR_MALLOC(w->nelements * sizeof *w->el_rho);
    w->el_le = QR_MALLOC(w->nelements * sizeof *w->el_le);
    if (!w->el_rho || !w->el_le)
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    qrU_parallel_each(walk_threads(w), s->ntriangles, element_means, w);
    return QR_OK;
}

/* How many elements each triangle gets (qrE_cuts), and where its first
   one is. */
static int walk_elements(qrW_Walk *w, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    size_t total = 0;
    for (size_t i = 0; i < s->ntriangles; i++) {
        double k = qrE_cuts(s, &s->triangles[i], w->opt->subdiv,
                            w->opt->max_edge);
        if (k * k > (double)(QR_MAX_ELEMENTS - total))
            return qrU_error(err, QR_EINPUT, "%s: more than %d elements; use a "
                             "larger --max-edge or a smaller --subdiv", s->name,
                             QR_MAX_ELEMENTS);
        w->face[i].ksub = (uint32_t)k;
        w->face[i].first = (uint32_t)total;  /* < QR_MAX_ELEMENTS */
        total += (size_t)(k * k);
    }
    w->nelements = total;
    return walk_element_means(w, err);
}

/* Emitter k's Le at barycentric (b1, b2) over its mean, per channel: the
   factor of the starting power of a path that leaves from there, so that
   uniform start points with w_0 Le(x) / mean(Le) follow Le(x) [Kel96]
   section 5 in the mean; 1 where the emitter has no texture. */
static void emission_factor(const qrW_Walk *w, size_t k, double b1, double b2,
                            double f[3])
{
    const qr_Scene *s = w->scene;
    const qr_Material *m = &s->materials[s->triangles[w->emit[k]].material];
    double uv[3][2], at[2], t[3], ke[3];
    const qr_Texture *tex = qrT_map(s, (size_t)w->emit[k], &m->ke_map, uv);
    qrT_at((const double(*)[2])uv, b1, b2, at);
    qrT_sample(tex, &m->ke_map, at[0], at[1], t);
    ke_scaled(w, m->ke, ke);
    for (int c = 0; c < 3; c++)
        f[c] = w->ele[k][c] > 0 ? ke[c] * t[c] / w->ele[k][c] : 0;
}

/* The largest starting power of emitter k, per channel: w_0 times the
   largest factor of emission_factor. */
static void start_max(const qrW_Walk *w, size_t k, double most[3])
{
    const qr_Scene *s = w->scene;
    if (!w->etex[k]) {
        memcpy(most, w->w0[k], 3 * sizeof *most);
        return;
    }
    const qr_Material *m = &s->materials[s->triangles[w->emit[k]].material];
    double uv[3][2], hi[3], ke[3];
    const qr_Texture *tex = qrT_map(s, (size_t)w->emit[k], &m->ke_map, uv);
    texel_max(w, tex, hi);
    ke_scaled(w, m->ke, ke);
    for (int c = 0; c < 3; c++)
        most[c] = w->ele[k][c] > 0 ? w->w0[k][c] * ke[c] * hi[c] / w->ele[k][c] : 0;
}

/* The paper's schedule's bound on the sum of all deposits, in units of
   w0_max, for any N up to n: a path continued past reflection l carries
   at most w0_max g^l, g = max rho / rho_bar, and at most floor(rho_bar^l
   n) paths make a hit at depth l (ALGORITHM.md section 4), each with at
   most QRW_SPEC_CAP specular segments after it. g^l <= rho_bar^-l <= n
   where a path reaches depth l (rho <= 1: qrS_specular), so the bound
   stays finite. */
static double paper_bound(const qrW_Walk *w, double g, uint64_t n)
{
    double start = (double)n, bound = 0, gl = 1;
    for (int l = 0; l < QRW_LEVELS && start >= 1; l++) {
        bound += floor(start) * gl;
        start *= w->rho_bar;
        gl *= g;
    }
    return w->spec ? bound * (1 + QRW_SPEC_CAP) : bound;
}

/* The fixed-point quantum, the same for every N (so that a continuation
   to a larger N adds to the same sums): a power of two, unit = 2^e, with
   the sum B of all deposits at N = QR_MAX_PATHS bounded in advance and
   below 2^126 / 2^e (no 128-bit sum overflows). A deposit of w0_max is
   then about 2^126 / B units: for the Cornell box 2^80 (B ~ 2^46), so
   every deposit above 2^-28 of the largest is an exact integer (walk.c,
   qrU_sum_of) and the smaller ones are rounded by less than 2^-80 of it. */
static void walk_unit(qrW_Walk *w)
{
    double g, w0max = 0, bound, qmax;
    walk_extremes(w, &qmax, &g);
    for (size_t k = 0; k < w->nemit; k++) {
        double most[3];
        start_max(w, k, most);
        for (int c = 0; c < 3; c++) w0max = fmax(w0max, most[c]);
    }
    if (w->absorb) {
        /* Powers stay at most w0 (g = 1). Path i reflects r_i times only if
           i + 1/2 < N qmax^r_i, so r_i < log(N / (i + 1/2)) / log(1/qmax),
           and as log is concave, sum_i log(N / (i + 1/2)) <= N: the paths
           make at most N / log(1/qmax) <= N / (1 - qmax) reflections in
           all, and N more first hits; each at most QR_MAX_REFLECTIONS. */
        double per = QR_MAX_REFLECTIONS + 1.0;
        if (qmax < 1) per = fmin(per, 1 + 1 / (1 - qmax));
        bound = (double)QR_MAX_PATHS * per;
    } else {
        bound = paper_bound(w, g, QR_MAX_PATHS);
    }
    int e, s = (int)floor(126 - log2(fmax(bound, 1)));
    frexp(w0max, &e);  /* w0max < 2^e */
    w->unit = ldexp(1, e - s);
    w->inv_unit = ldexp(1, s - e);
}

/* The absorbing walk's plan for n paths into ranges (if not NULL): how
   many of its numbers path i steps, the 2j + 4 of the j reflections it
   would make at the constant survival rate r = min(rho_bar, 0.95), that
   is while i + 1/2 < n r^(l+1). Only a guess of its length, for speed:
   the ranges cover all paths, and a path that goes deeper takes its
   further numbers one by one (number_at). Returns the ranges' count. */
static int walk_plan(const qrW_Walk *w, uint64_t n, qr_Range *ranges)
{
    uint64_t end = n;
    double r = fmin(w->rho_bar, 0.95), b = (double)n;
    int j = 0;
    while (end > 0) {
        b *= r;
        /* The first i with i + 1/2 >= b; b only falls (r <= 1), so
           begin <= end. */
        uint64_t begin = b > 0.5 ? (uint64_t)ceil(b - 0.5) : 0;
        if (j == QR_MAX_DIMS / 2 - 3) begin = 0;  /* not reached: r <= 0.95 */
        if (ranges) ranges[j] = (qr_Range){begin, end, j};
        end = begin;
        j++;
    }
    return j;
}

/* The paper's schedule; path 0's reflections fix the Halton dimensions. */
static int walk_schedule(qrW_Walk *w, qr_Error *err)
{
    if (w->absorb) {
        /* Its Halton dimensions are the plan's at QR_MAX_PATHS, the same
           for every N (number_at: past them numbers are hashed). */
        w->nranges = walk_plan(w, w->opt->paths, w->ranges);
        w->untraced = 0;
        w->dims = 2 * (walk_plan(w, QR_MAX_PATHS, NULL) - 1) + 4;
        return QR_OK;
    }
    w->nranges = qr_schedule(w->opt->paths, w->rho_bar, w->ranges,
                             QR_MAX_DIMS / 2 - 2, &w->untraced);
    if (w->nranges < 0)
        return qrU_error(err, QR_EINPUT,
                         "%s: rho_bar = %.6f is so close to 1 that path 0 would "
                         "need more than %d reflections", w->scene->name,
                         w->rho_bar, QR_MAX_DIMS / 2 - 3);
    /* The paper's loop ends once floor(rho_bar^j N) stops falling, which
       leaves up to about 1 / (1 - rho_bar) of the lowest paths untraced
       (docs/NUMERICS.md, "Departures"): a bias of O(1/N), unless that is
       most of N. */
    uint64_t n = w->opt->paths;
    if (w->untraced > n / 100) {
        double need = ceil(100 / (1 - w->rho_bar)),
               most = pow(1 / w->rho_bar, QR_MAX_DIMS / 2 - 3);
        char hint[120];
        if (need <= most)
            snprintf(hint, sizeof hint, "give -n %.3g or more", need);
        else
            snprintf(hint, sizeof hint, "no -n keeps path 0 within %d "
                     "reflections", QR_MAX_DIMS / 2 - 3);
        return qrU_error(err, QR_EINPUT,
                         "%s: rho_bar = %.6f: the paper's scheduler would leave "
                         "paths 0 .. %llu of %llu untraced (more than 1 %%); "
                         "%s", w->scene->name, w->rho_bar,
                         (unsigned long long)w->untraced - 1,
                         (unsigned long long)n, hint);
    }
    w->dims = 2 * (w->nranges > 0 ? w->nranges - 1 : 0) + 4;
    return QR_OK;
}

/* ---- Specular reflection ([Kel96] 3.2) ------------------------------------- */

/* Each material's specular part (qrW_Spec), and where a material's Kd and
   Ks must be scaled (qrS_specular: lobe_max max Ks + max Kd above 1), the
   walk's own copy of the scene with them scaled, which it then reads
   instead. Nothing is made when no material has a specular part. */
static int walk_specular(qrW_Walk *w, qr_Error *err)
{
    const qr_Scene *s = w->scene;
    int any = 0, scaled = 0;
    for (size_t m = 0; m < s->nmaterials; m++) {
        double lobe, scale;
        int kind = qrS_specular(&s->materials[m], &lobe, &scale);
        any |= kind != QRS_DIFFUSE;
        scaled |= kind != QRS_DIFFUSE && scale < 1;
    }
    if (!any) return QR_OK;
    w->spec = qrU_calloc(s->nmaterials + 1, sizeof *w->spec);
    if (scaled) {
        w->scaled = *s;
        w->scaled.materials = QR_MALLOC(s->nmaterials * sizeof *s->materials);
        if (w->scaled.materials)
            memcpy(w->scaled.materials, s->materials, s->nmaterials * sizeof *s->materials);
    }
    if (!w->spec || (scaled && !w->scaled.materials))
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    for (size_t m = 0; m < s->nmaterials; m++) {
        double lobe, scale;
        qrW_Spec *sp = &w->spec[m];
        sp->kind = qrS_specular(&s->materials[m], &lobe, &scale);
        if (sp->kind == QRS_DIFFUSE) continue;
        if (scaled) {
            qr_Material *mt = &w->scaled.materials[m];
            for (int c = 0; c < 3; c++) {
                mt->kd[c] *= scale;
                mt->ks[c] *= scale;
            }
        }
        const qr_Material *mt = scaled ? &w->scaled.materials[m] : &s->materials[m];
        sp->n = mt->ns > 0 ? mt->ns : 0;
        sp->max_ks = fmax(mt->ks[0], fmax(mt->ks[1], mt->ks[2]));
        sp->max_kd = fmax(mt->kd[0], fmax(mt->kd[1], mt->kd[2]));
        sp->q = fmin(1, lobe * sp->max_ks + sp->max_kd);
        sp->ps = lobe * sp->max_ks / (lobe * sp->max_ks + sp->max_kd);
    }
    if (scaled) w->scene = &w->scaled;
    return QR_OK;
}

int qrW_init(qrW_Walk *w, const qr_Scene *s, const qr_Options *opt,
             qr_Error *err)
{
    double emitted;
    memset(w, 0, sizeof *w);
    w->scene = s;
    w->opt = opt;
    w->absorb = opt->walk == QR_WALK_ABSORB;
    int rc = walk_texels(w, err);
    w->ke_exp = rc == QR_OK ? ke_exponent(w) : 0;
    if (rc == QR_OK) rc = walk_alloc(w, err);
    if (rc == QR_OK && !opt->no_specular) rc = walk_specular(w, err);
    if (rc == QR_OK) rc = walk_reflectance(w, &emitted, err);
    if (rc == QR_OK) rc = walk_emitters(w, emitted, err);
    if (rc == QR_OK) rc = walk_elements(w, err);
    if (rc == QR_OK) {
        double t0 = qrU_seconds();
        rc = qrB_build_threads(&w->bvh, s, opt->threads, err);
        w->build_seconds = qrU_seconds() - t0;
        w->coplanar_t = ldexp(w->bvh.big, -12);
        w->coplanar_d = ldexp(w->bvh.big, -40);
    }
    if (rc == QR_OK) rc = walk_schedule(w, err);
    if (rc == QR_OK) {
        walk_unit(w);
        if (qrH_table_init(&w->halton, w->dims, opt->sequence, opt->seed))
            rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", s->name);
    }
    if (rc != QR_OK) qrW_free(w);
    return rc;
}

static const char *const walk_names[] = {"absorb", "paper"};

const char *qr_walk_name(qr_Walk walk)
{
    return (unsigned)walk < 2 ? walk_names[walk] : NULL;
}

int qr_walk_parse(const char *name, qr_Walk *walk)
{
    for (int k = 0; k < 2; k++)
        if (!strcmp(name, walk_names[k])) {
            *walk = (qr_Walk)k;
            return 0;
        }
    return -1;
}

/* ---- Tallies --------------------------------------------------------------- */

int qrW_tally_init(const qrW_Walk *w, qrW_Tally *t)
{
    memset(t, 0, sizeof *t);
    t->phi = qrU_calloc(w->nelements + 1, sizeof *t->phi);
    if (!w->absorb) t->level = qrU_calloc(QRW_LEVELS, sizeof *t->level);
    t->zero = 1;
    return t->phi && (w->absorb || t->level) ? 0 : -1;
}

void qrW_tally_free(qrW_Tally *t)
{
    QR_FREE(t->phi);
    QR_FREE(t->level);
    QR_FREE(t->stops);
    memset(t, 0, sizeof *t);
}

void qrW_tally_clear(const qrW_Walk *w, qrW_Tally *t)
{
    memset(t->phi, 0, w->nelements * sizeof *t->phi);
    if (t->level) memset(t->level, 0, QRW_LEVELS * sizeof *t->level);
    memset(t->escaped, 0, sizeof t->escaped);
    memset(t->truncated, 0, sizeof t->truncated);
    t->rays = 0;
    t->deepest = 0;
    t->nstops = 0;
    t->zero = 1;
}

static void sums_move(qr_Sum (*to)[3], qr_Sum (*from)[3], size_t n)
{
    for (size_t e = 0; e < n; e++)
        for (int c = 0; c < 3; c++) {
            qrU_sum_add(&to[e][c], from[e][c]);
            from[e][c] = (qr_Sum){0, 0};
        }
}

void qrW_tally_move(const qrW_Walk *w, qrW_Tally *to, qrW_Tally *from)
{
    if (to->zero) {
        /* Into an empty tally: the arrays swapped, not added (the conference
           room's are 16 MB); from gets the zeros. */
        qr_Sum(*phi)[3] = to->phi, (*level)[3] = to->level;
        to->phi = from->phi;
        to->level = from->level;
        from->phi = phi;
        from->level = level;
        to->zero = 0;
    } else {
        sums_move(to->phi, from->phi, w->nelements);
        if (from->level) sums_move(to->level, from->level, QRW_LEVELS);
    }
    sums_move(&to->escaped, &from->escaped, 1);
    sums_move(&to->truncated, &from->truncated, 1);
    to->rays += from->rays;
    from->rays = 0;
    from->zero = 1;
    if (from->deepest > to->deepest) to->deepest = from->deepest;
    from->deepest = 0;
    to->nomem |= from->nomem;
    qrW_tally_keep(to, from->stops, from->nstops);
    from->nstops = 0;
}

static void sums_take(qr_Sum (*to)[3], const qr_Sum (*from)[3], size_t n)
{
    for (size_t e = 0; e < n; e++)
        for (int c = 0; c < 3; c++) qrU_sum_sub(&to[e][c], from[e][c]);
}

void qrW_tally_take(const qrW_Walk *w, qrW_Tally *to, const qrW_Tally *from)
{
    to->zero = 0;
    sums_take(to->phi, (const qr_Sum(*)[3])from->phi, w->nelements);
    sums_take(&to->escaped, (const qr_Sum(*)[3])&from->escaped, 1);
    sums_take(&to->truncated, (const qr_Sum(*)[3])&from->truncated, 1);
    if (from->level) sums_take(to->level, (const qr_Sum(*)[3])from->level, QRW_LEVELS);
    to->rays -= from->rays;
}

/* ---- The scheduler (ALGORITHM.md section 4) ------------------------------ */

int qrW_range_of(const qr_Range *ranges, int n, uint64_t i)
{
    /* ranges[k] = [begin, end), begin falling as k grows, one after the
       other (the schedule's and the plan's): a binary search. */
    int lo = 0, hi = n - 1;
    while (lo <= hi) {
        int mid = lo + (hi - lo) / 2;
        if (i >= ranges[mid].end) hi = mid - 1;
        else if (i < ranges[mid].begin) lo = mid + 1;
        else return ranges[mid].reflections;
    }
    return -1;
}

/* [Kel96] 3.1, line by line; start is a double as in the paper. */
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
       are then never traced (docs/NUMERICS.md, "Departures"). */
    *untraced = end;
    return j;
}

/* ---- One path (ALGORITHM.md sections 3 and 4) ---------------------------- */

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
void qrW_turn(double v, double *c, double *s)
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

void qrW_cosine_dir(const double n[3], double u, double v, double d[3])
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

void qrW_ray_origin(const qr_Scene *s, int32_t tri, double b1, double b2, double x[3])
{
    ray_origin(s, tri, b1, b2, x);
}

/* [CA74]: cell c covers [c / ncells, (c + 1) / ncells) and holds the
   answer for its lower end; as cdf rises, that of any v in the cell is the
   same or a later one, found by a short scan (with ncells >= 2 n, rarely
   more than one step). No rounding anywhere: ncells is a power of two, so
   c / ncells and v ncells are exact. */
int qrW_guide_init(qrW_Guide *g, const double *cdf, size_t n)
{
    QR_ASSERT(n >= 1 && n <= UINT32_MAX);
    g->cdf = cdf;
    g->n = n;
    g->ncells = 2;
    while (g->ncells < 2 * n) g->ncells *= 2;
    if (!(g->cell = QR_MALLOC(g->ncells * sizeof *g->cell))) return QR_ENOMEM;
    for (size_t c = 0, k = 0; c < g->ncells; c++) {
        double v = (double)c / (double)g->ncells;
        while (k + 1 < n && cdf[k] <= v) k++;
        g->cell[c] = (uint32_t)k;
    }
    return QR_OK;
}

static inline size_t guide_find(const qrW_Guide *g, double v)
{
    size_t c = (size_t)(v * (double)g->ncells);
    size_t k = g->cell[c < g->ncells ? c : g->ncells - 1];
    while (k + 1 < g->n && g->cdf[k] <= v) k++;
    return k;
}

size_t qrW_guide_find(const qrW_Guide *g, double v)
{
    return guide_find(g, v);
}

/* Whether triangle b lies in the plane of triangle a, the one the ray from
   x leaves. Such a hit is rounding: a ray leaves its plane at once and
   never comes back to it, so it meets a coplanar triangle (a lamp lying on
   a wall) only at t ~ 0; the walk looks past it. Parallel within 1e-9 and
   x within 2^-40 of the scene's largest coordinate of b's plane: rounding
   is 2^-52 of it, and a real gap that thin is below what the float boxes
   tell apart anyway. */
static inline int in_plane(const double na[3], const double nb[3], const double p[3],
                           const double x[3], double coplanar_d)
{
    double c = na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2];
    if (!(fabs(c) > 1 - 1e-9)) return 0;
    double dist = nb[0] * (x[0] - p[0]) + nb[1] * (x[1] - p[1]) +
                  nb[2] * (x[2] - p[2]);
    return fabs(dist) <= coplanar_d;
}

static inline int in_plane_of(const qrW_Walk *w, int32_t a, int32_t b,
                              const double x[3])
{
    /* Callers test only hits nearer than coplanar_t = 2^-12 of the scene's
       largest coordinate: a hit in the plane is within 2^-40 of it of the
       plane, and a ray leaves its plane at 2^-26.5 at the least (the cosine
       map's sqrt(1 - u) for u < 1), so it lies nearer than that. */
    return in_plane(w->face[a].n, w->face[b].n,
                    w->scene->vertices[w->scene->triangles[b].v[0]], x, w->coplanar_d);
}

int qrW_in_plane(const double na[3], const double nb[3], const double p[3],
                 const double x[3], double coplanar_d)
{
    return in_plane(na, nb, p, x, coplanar_d);
}

/* Adds power to a fixed-point sum; the rounding depends on power alone
   (and inv_unit is a power of two: power inv_unit is exact). */
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline void deposit(const qrW_Walk *w, qr_Sum sum[3], const double power[3])
{
    for (int c = 0; c < 3; c++)
        qrU_sum_add(&sum[c], qrU_sum_of(power[c] * w->inv_unit));
}

void qrW_tally_keep(qrW_Tally *t, const qr_Stop *stops, size_t n)
{
    if (t->nomem || n == 0) return;
    if (n > t->cap - t->nstops) {
        size_t cap = t->cap ? t->cap : 1024;
        while (cap - t->nstops < n && cap < SIZE_MAX / 2 / sizeof *stops) cap *= 2;
        qr_Stop *more = cap - t->nstops >= n ? QR_REALLOC(t->stops, cap * sizeof *more) : NULL;
        if (!more) {
            t->nomem = 1;
            return;
        }
        t->stops = more;
        t->cap = cap;
    }
    memcpy(t->stops + t->nstops, stops, n * sizeof *stops);
    t->nstops += n;
}

/* Keeps where path i stopped because of N, as it arrived at hit (qr_Stop),
   if the tally keeps stops. */
static void stop_at(qrW_Tally *t, uint64_t i, const qrB_Hit *hit, const double d[3],
                    const double power[3], int l, int seg, double prod)
{
    if (!t->keep) return;
    qr_Stop st;
    memset(&st, 0, sizeof st);
    st.path = i;
    st.tri = hit->tri;
    st.reflections = (uint16_t)l;  /* both at most QR_MAX_REFLECTIONS */
    st.segment = (uint16_t)seg;
    st.b[0] = hit->b1;
    st.b[1] = hit->b2;
    memcpy(st.d, d, sizeof st.d);
    memcpy(st.power, power, sizeof st.power);
    st.survival = prod;
    qrW_tally_keep(t, &st, 1);
}

/* An event's common part: what, which segment and triangle, where, which
   way, with what power. */
static void event_at(qr_PathEvent *ev, int kind, int segment, int32_t tri,
                     const double x[3], const double d[3],
                     const double power[3])
{
    memset(ev, 0, sizeof *ev);
    ev->kind = kind;
    ev->segment = segment;
    ev->tri = tri;
    memcpy(ev->x, x, sizeof ev->x);
    memcpy(ev->d, d, sizeof ev->d);
    memcpy(ev->power, power, sizeof ev->power);
}

/* Tells rec of an event, if there is a recorder (qr_trace_path), its
   powers scaled back from the walk's units of 2^ke_exp (ke_scaled), and
   from N w to w. */
static void record(const qrW_Walk *w, const qrW_Recorder *rec, qr_PathEvent *ev)
{
    if (!rec) return;
    double n = (double)w->opt->paths;
    for (int c = 0; c < 3; c++) {
        ev->power[c] = ldexp(ev->power[c] / n, w->ke_exp);
        ev->after[c] = ldexp(ev->after[c] / n, w->ke_exp);
    }
    rec->fn(rec->ud, ev);
}

/* A path's numbers: v[0 .. have-1] as stepped; further ones as asked for,
   in increasing order, by number_at. */
typedef struct Numbers {
    const double *v;
    int have;
    uint64_t index;          /* the path's vector, i + first (random: i) */
    uint64_t lcg;            /* random: the stream after v[have-1] */
} Numbers;

/* Number d >= nb->have of the path: below the table's dimensions the
   sequence's own (Halton from the digits, bit for bit what stepping gives;
   drand48 on along the path's block), beyond them a hash of (seed, index,
   d): the deep reflections of the absorbing walk, past any the plan saw. */
static double number_at(const qrW_Walk *w, Numbers *nb, int d)
{
    if (d < w->dims) {
        if (w->opt->sequence == QR_SEQ_RANDOM) return qrH_lcg_next(&nb->lcg);
        return qrH_direct(&w->halton, d, nb->index);
    }
    return qrH_hashed(w->opt->seed, nb->index, d);
}

/* Number k of the specular decisions of path index's segment seg: a hash
   of them, so a pure function of the path as the Halton numbers are. */
static double spec_number(const qrW_Walk *w, uint64_t index, int seg, int k)
{
    return qrH_hashed(w->opt->seed ^ 0x5bd1e9955bd1e995ull, index, 4 * seg + k);
}

double qrW_specular_dir(const qrW_Spec *sp, const double d[3],
                        const double n[3], double u1, double u2, double out[3])
{
    double dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2], r[3];
    for (int c = 0; c < 3; c++) r[c] = d[c] - 2 * dn * n[c];
    if (sp->kind == QRS_MIRROR) {
        memcpy(out, r, sizeof r);
        return -dn;
    }
    double ca = pow(u1, 1 / (sp->n + 1)), sa = sqrt(fmax(0, 1 - ca * ca)), cp, sp_;
    qrW_turn(u2, &cp, &sp_);
    double l[3] = {sa * cp, sa * sp_, ca};
    to_frame(r, l, out);
    return out[0] * n[0] + out[1] * n[1] + out[2] * n[2];
}

/* A textured hit (b1, b2) on triangle tri of material m: rho(x) = Kd
   T(u, v), the survival rate q (the absorbing walk's max_c rho_c(x), the
   paper's rho_bar) and the factor rho(x) / q. 0 if the triangle has no
   texture coordinates (the plain values hold). */
static int texture_at(const qrW_Walk *w, int32_t tri, int32_t m, double b1,
                      double b2, double rho[3], double *q, double at[3])
{
    const qr_Material *mt = &w->scene->materials[m];
    double uv[3][2], x[2], t[3];
    const qr_Texture *tex = qrT_map(w->scene, (size_t)tri, &mt->kd_map, uv);
    if (!tex) return 0;
    qrT_at((const double(*)[2])uv, b1, b2, x);
    qrT_sample(tex, &mt->kd_map, x[0], x[1], t);
    for (int c = 0; c < 3; c++) rho[c] = mt->kd[c] * t[c];
    *q = w->absorb ? fmax(rho[0], fmax(rho[1], rho[2])) : w->rho_bar;
    for (int c = 0; c < 3; c++) at[c] = *q > 0 ? rho[c] / *q : 0;
    return 1;
}

/* ---- TracePath(i, j) (ALGORITHM.md section 4) -------------------------------- */

/* A particle: where it is (x), which way it goes (d), the power it
   carries (N w, walk.c's header), the triangle it is on and the hit that
   brought it there, its diffuse reflections l and its rays seg (specular
   segments lengthen a path without being reflections of the schedule),
   and the absorbing walk's product q_1 ... q_l of survival rates. At a
   hit, the surface there: the normal n on the side the particle came
   from, the diffuse reflectance rho, the factor at of the power (3.3) and
   the survival rate q. next, if have_next: its next direction in the
   frame of n, computed before the cast (docs/PERFORMANCE.md). */
typedef struct Particle {
    double x[3], d[3], power[3];
    qrB_Hit hit;
    int32_t tri;
    int l, seg;
    double prod;
    double n[3], rho[3], at[3], q;
    double next[3];
    int have_next;
} Particle;

/* What a recorder (qr_trace_path) hears of a path: the event of the hit
   being made, told when the particle leaves it. A walk traced with a NULL
   hook (the bulk walk: trace_path) has all of it compiled out. */
typedef struct Hook {
    const qrW_Recorder *rec;
    qr_PathEvent ev;
} Hook;

static inline void hook_start(const qrW_Walk *w, Hook *hk, const Particle *p, size_t k,
                              const double *v, int j)
{
    if (!hk) return;
    event_at(&hk->ev, QR_PATH_START, 0, p->tri, p->x, p->d, p->power);
    hk->ev.emitter = k;
    hk->ev.coords = v;
    hk->ev.ncoords = hk->rec->ncoords > 0 ? hk->rec->ncoords
                   : hk->rec->ncoords < 0 ? 0 : 2 * j + 4;
    record(w, hk->rec, &hk->ev);
}

static inline void hook_hit(Hook *hk, const Particle *p, size_t e)
{
    if (!hk) return;
    event_at(&hk->ev, QR_PATH_HIT, p->seg, p->tri, p->x, p->d, p->power);
    hk->ev.element = e;
    hk->ev.t = p->hit.t;
    for (int c = 0; c < 3; c++) hk->ev.x[c] = p->x[c] + p->hit.t * p->d[c];
}

/* The hit's event told: the particle reflected with power after, or (NULL)
   ended there. */
static inline void hook_leave(const qrW_Walk *w, Hook *hk, const double *after)
{
    if (!hk) return;
    if (after) {
        hk->ev.reflected = 1;
        memcpy(hk->ev.after, after, sizeof hk->ev.after);
    }
    record(w, hk->rec, &hk->ev);
}

static inline void hook_escape(const qrW_Walk *w, Hook *hk, const Particle *p)
{
    if (!hk) return;
    event_at(&hk->ev, QR_PATH_ESCAPE, p->seg, -1, p->x, p->d, p->power);
    record(w, hk->rec, &hk->ev);
}

/* A start from the sky or the sun, emitter k >= nfaces (outside.c): w,
   the direction back to the light, by (v_2, v_3): for the sky uniform over
   the hemisphere about its pole, cos = v_2, phi = 2 pi v_3; for the sun
   cos(w, s)-distributed in its cone, sin^2 = v_2 sin^2 a (the sky's
   frame, and the sun's, made once in walk_emitters). The start point x by
   (u, v_1), uniform on the disk: at radius disk sqrt(u), angle 2 pi v_1,
   about centre + radius w' (w' = w for the sky, the sun's axis), in a
   frame about w'; the particle travels along -w. */
static void outside_start(const qrW_Walk *w, size_t k, double u, const double *v,
                          double x[3], double d[3])
{
    const qrO_Light *o = &w->outside[k - w->nfaces];
    double l[3], back[3], t[3], b[3], c, s;
    if (o->sun) {
        cosine_local(v[2] * o->sin2, v[3], l);
    } else {
        double r = sqrt(fmax(0, 1 - v[2] * v[2]));
        turn(v[3], &c, &s);
        l[0] = c * r, l[1] = s * r, l[2] = v[2];
    }
    from_frame(w->eframe[k][0], w->eframe[k][1], o->axis, l, back);
    const double *pole = o->sun ? o->axis : back;
    if (o->sun) {
        memcpy(t, w->eframe[k][0], sizeof t);
        memcpy(b, w->eframe[k][1], sizeof b);
    } else {
        frame_of(back, t, b);
    }
    double r = o->disk * sqrt(u);
    turn(v[1], &c, &s);
    for (int i = 0; i < 3; i++) {
        x[i] = o->centre[i] + o->radius * pole[i] + r * (c * t[i] + s * b[i]);
        d[i] = -back[i];
    }
}

/* The start (ALGORITHM.md section 3): v_0 chooses the emitter k, P(k-1) <=
   v_0 < P(k), and is rescaled inside that interval to u; (u, v_1) the start
   point, area preserving [SWZ96]: s = sqrt(u), barycentric (s (1 - v_1),
   s v_1); (v_2, v_3) the first direction, about the emitter's front normal
   (its frame made once, in walk_emitters); the power N w_0 = P_k / p_k. */
static inline void particle_start(const qrW_Walk *w, const double *v, int j, Particle *p,
                                  Hook *hk)
{
    size_t k = guide_find(&w->guide, v[0]);
    double lo = k > 0 ? w->cdf[k - 1] : 0;
    double u = (v[0] - lo) / (w->cdf[k] - lo);
    if (u >= 1) u = 0x1.fffffffffffffp-1;  /* rounding only; keeps s < 1 */
    double s = sqrt(u), local[3];
    p->tri = w->emit[k];
    memcpy(p->power, w->w0[k], sizeof p->power);
    if (k >= w->nfaces) {
        outside_start(w, k, u, v, p->x, p->d);
    } else {
        ray_origin(w->scene, p->tri, s * (1 - v[1]), s * v[1], p->x);
        if (w->etex[k]) {
            double f[3];
            emission_factor(w, k, s * (1 - v[1]), s * v[1], f);
            for (int c = 0; c < 3; c++) p->power[c] *= f[c];
        }
        cosine_local(v[2], v[3], local);
        from_frame(w->eframe[k][0], w->eframe[k][1], w->face[p->tri].n, local, p->d);
    }
    p->l = p->seg = 0;
    p->prod = 1;
    p->have_next = 0;
    hook_start(w, hk, p, k, v, j);
}

/* h(x, w) of (3.2), past hits in the plane the ray leaves (in_plane_of),
   and Phi_k(x_{l+1}) += w on the element hit: 1; or 0, the particle
   escaped with its power. */
static inline int particle_cast(const qrW_Walk *w, qrW_Tally *tally, Particle *p, Hook *hk)
{
    qrB_Hit hit;
    tally->rays++;
    int found = qrB_intersect(&w->bvh, p->x, p->d, INFINITY, p->tri, &hit);
    while (found && hit.t < w->coplanar_t && p->tri >= 0 &&
           in_plane_of(w, p->tri, hit.tri, p->x))
        found = qrB_intersect_after(&w->bvh, p->x, p->d, hit.t, INFINITY, p->tri, &hit);
    if (!found) {
        deposit(w, tally->escaped, p->power);
        hook_escape(w, hk, p);
        return 0;
    }
    const qrW_Face *f = &w->face[hit.tri];
    size_t e = f->first + qrE_local(f->ksub, hit.b1, hit.b2);
    p->hit = hit;
    p->tri = hit.tri;
    deposit(w, tally->phi[e], p->power);
    hook_hit(hk, p, e);
    return 1;
}

/* The surface at the particle's hit: n toward the side it came from; rho,
   at and q its material's, or at a textured hit rho(x) = Kd T(u, v)
   [Kel96] section 5. */
static inline void particle_surface(const qrW_Walk *w, Particle *p)
{
    const qrW_Face *f = &w->face[p->tri];
    double sgn = p->d[0] * f->n[0] + p->d[1] * f->n[1] + p->d[2] * f->n[2] > 0 ? -1 : 1;
    for (int c = 0; c < 3; c++) p->n[c] = sgn * f->n[c];
    int32_t m = w->scene->triangles[p->tri].material;
    p->q = w->surv[m];
    if (!w->textured[m] ||
        !texture_at(w, p->tri, m, p->hit.b1, p->hit.b2, p->rho, &p->q, p->at)) {
        memcpy(p->rho, w->scene->materials[m].kd, sizeof p->rho);
        memcpy(p->at, w->atten[m], sizeof p->at);
    }
}

/* The particle's specular part, or NULL: a material with Ks. */
static inline const qrW_Spec *spec_of(const qrW_Walk *w, const Particle *p)
{
    int32_t m = w->scene->triangles[p->tri].material;
    return w->spec && w->spec[m].kind ? &w->spec[m] : NULL;
}

/* The diffuse branch of a material with a specular part, of probability
   1 - ps: the absorbing walk's survival is decided (q 1 here), w *= rho /
   max Kd; the paper's, rho' = rho / (1 - ps) and w *= rho' / rho_bar. */
static inline void diffuse_branch(const qrW_Walk *w, const qrW_Spec *sp, Particle *p)
{
    for (int c = 0; c < 3; c++) {
        double rho = p->rho[c];
        p->rho[c] = w->absorb ? rho : rho / (1 - sp->ps);
        p->at[c] = w->absorb ? rho / sp->max_kd : p->rho[c] / w->rho_bar;
    }
    p->q = w->absorb ? 1 : w->rho_bar;
}

enum { BRANCH_DIFFUSE, BRANCH_SPECULAR, BRANCH_END };

/* [Kel96] 3.2 at a surface with a specular part: a random decision between
   the specular and the diffuse reflection (a number hashed from the path
   and segment: a pure function of the path as the Halton numbers are). A
   specular segment lengthens the path, takes no number of the sequence and
   is no reflection of the schedule; the absorbing walk's survival by the
   index comes first, with the surface's whole reflectance q. Returns
   BRANCH_SPECULAR with the particle leaving in its new direction,
   BRANCH_DIFFUSE with the diffuse branch's factors (diffuse_branch), or
   BRANCH_END where the path ends. */
static inline int specular_step(const qrW_Walk *w, qrW_Tally *tally, const qrW_Spec *sp,
                                uint64_t index, uint64_t i, int j, Particle *p, Hook *hk)
{
    const double *kd = w->scene->materials[w->scene->triangles[p->tri].material].kd,
                 *ks = w->scene->materials[w->scene->triangles[p->tri].material].ks;
    if (p->seg + 1 >= QR_MAX_REFLECTIONS || (w->absorb && p->l == j) ||
        (!w->absorb && p->seg - p->l >= QRW_SPEC_CAP)) {
        double left[3];
        for (int c = 0; c < 3; c++) left[c] = p->power[c] * (kd[c] + ks[c]);
        deposit(w, tally->truncated, left);
        hook_leave(w, hk, NULL);
        return BRANCH_END;
    }
    if (w->absorb) {
        if (!((double)i + 0.5 < (double)w->opt->paths * (p->prod * sp->q))) {
            stop_at(tally, i, &p->hit, p->d, p->power, p->l, p->seg, p->prod);
            hook_leave(w, hk, NULL);
            return BRANCH_END;  /* absorbed here: at a larger N, perhaps not */
        }
        p->prod *= sp->q;
    }
    if (!(spec_number(w, index, p->seg, 0) < sp->ps)) {
        diffuse_branch(w, sp, p);
        return BRANCH_DIFFUSE;
    }
    /* The paper's walk: a roulette of rate q for the segment. */
    double dir[3], cs = 0;
    if (w->absorb || spec_number(w, index, p->seg, 1) < sp->q)
        cs = qrW_specular_dir(sp, p->d, p->n, spec_number(w, index, p->seg, 2),
                              spec_number(w, index, p->seg, 3), dir);
    if (!(cs > 0)) {  /* absorbed, or the lobe below the surface */
        hook_leave(w, hk, NULL);
        return BRANCH_END;
    }
    /* w *= Ks (lobe_max cos) / (q ps): Ks / max Ks (times cos for a lobe),
       at most 1. */
    double g = sp->kind == QRS_GLOSSY ? cs : 1;
    for (int c = 0; c < 3; c++) p->power[c] *= ks[c] / sp->max_ks * g;
    hook_leave(w, hk, p->power);
    if (p->power[0] == 0 && p->power[1] == 0 && p->power[2] == 0) return BRANCH_END;
    ray_origin(w->scene, p->tri, p->hit.b1, p->hit.b2, p->x);
    memcpy(p->d, dir, sizeof dir);
    return BRANCH_SPECULAR;
}

/* The particle's next direction in the frame of the normal, (v_{2l+4},
   v_{2l+5}) for reflection l + 1 (the paper's (v_{2l+2}, v_{2l+3}), its
   reflections counted from 1), computed before the cast where the path's
   stepped numbers hold them. */
static inline void early_next(const Numbers *nb, int j, Particle *p)
{
    p->have_next = p->l < j && 2 * p->l + 5 < nb->have;
    if (p->have_next) cosine_local(nb->v[2 * p->l + 4], nb->v[2 * p->l + 5], p->next);
}

/* (3.3) w *= rho(x) / q (the paper's q = rho_bar), and the reflection into
   the hemisphere the particle came from: 1, or 0 where every further
   deposit would add zero. */
static inline int reflect(const qrW_Walk *w, Numbers *nb, Particle *p, Hook *hk)
{
    p->prod *= p->q;  /* the paper's walk has its schedule, j */
    for (int c = 0; c < 3; c++) p->power[c] *= p->at[c];
    hook_leave(w, hk, p->power);
    if (p->power[0] == 0 && p->power[1] == 0 && p->power[2] == 0) return 0;
    if (!p->have_next) {
        /* In this order: drand48's stream goes on one number a call. */
        double u1 = number_at(w, nb, 2 * p->l + 4);
        double u2 = number_at(w, nb, 2 * p->l + 5);
        cosine_local(u1, u2, p->next);
    }
    ray_origin(w->scene, p->tri, p->hit.b1, p->hit.b2, p->x);
    to_frame(p->n, p->next, p->d);
    p->l++;
    p->seg++;
    return 1;
}

/* The paper's walk, the cast to the next diffuse hit: casts (specular
   segments between) until the particle is at a diffuse hit, its deposits
   made, and the power it would carry on, rho w, summed at its depth (the
   part no later path stands for, a share that depends on N, qmcrad.c):
   1; 0 if the path ended on the way. */
static inline int paper_arrive(const qrW_Walk *w, qrW_Tally *tally, Numbers *nb, int j,
                               uint64_t i, Particle *p, Hook *hk)
{
    for (;; p->seg++) {
        early_next(nb, j, p);
        if (!particle_cast(w, tally, p, hk)) return 0;
        particle_surface(w, p);
        const qrW_Spec *sp = spec_of(w, p);
        int branch = sp ? specular_step(w, tally, sp, nb->index, i, j, p, hk) : BRANCH_DIFFUSE;
        if (branch == BRANCH_END) return 0;
        if (branch == BRANCH_DIFFUSE) break;
    }
    double left[3];
    for (int c = 0; c < 3; c++) left[c] = p->power[c] * p->rho[c];
    deposit(w, tally->level[p->l], left);
    return 1;
}

/* TracePath(i, j) of [Kel96] 3.1, the paper's walk, on from a particle at
   a diffuse hit with its deposits made: it stops at reflection j, the
   scheduler's (kept as a stop: at a larger N, perhaps not), and is
   attenuated by rho / rho_bar at each reflection instead of being killed.
   Returns the reflections it made. */
static inline int paper_walk(const qrW_Walk *w, qrW_Tally *tally, Numbers *nb, int j,
                             uint64_t i, Particle *p, Hook *hk)
{
    for (;;) {
        if (p->l == j) {
            stop_at(tally, i, &p->hit, p->d, p->power, p->l, p->seg, p->prod);
            hook_leave(w, hk, NULL);
            return p->l;
        }
        if (!reflect(w, nb, p, hk) || !paper_arrive(w, tally, nb, j, i, p, hk)) return p->l;
    }
}

/* The absorbing walk, on from a particle at a hit with its deposit made:
   past every surface while i + 1/2 < N q_1 ... q_l (q the surface's
   largest reflectance; kept as a stop where it fails: at a larger N,
   perhaps not), attenuated by rho / q <= 1, and at most j =
   QR_MAX_REFLECTIONS times (beyond, rho w is truncated). Returns the
   reflections it made. */
static inline int absorb_walk(const qrW_Walk *w, qrW_Tally *tally, Numbers *nb, int j,
                              uint64_t i, Particle *p, Hook *hk)
{
    for (;;) {
        particle_surface(w, p);
        const qrW_Spec *sp = spec_of(w, p);
        int branch = sp ? specular_step(w, tally, sp, nb->index, i, j, p, hk) : BRANCH_DIFFUSE;
        if (branch == BRANCH_END) return p->l;
        if (branch == BRANCH_DIFFUSE) {
            if (p->l == j) {
                double left[3];
                for (int c = 0; c < 3; c++) left[c] = p->power[c] * p->rho[c];
                deposit(w, tally->truncated, left);
                hook_leave(w, hk, NULL);
                return p->l;
            }
            if (!((double)i + 0.5 < (double)w->opt->paths * (p->prod * p->q))) {
                stop_at(tally, i, &p->hit, p->d, p->power, p->l, p->seg, p->prod);
                hook_leave(w, hk, NULL);
                return p->l;  /* absorbed here: at a larger N, perhaps not */
            }
            if (!reflect(w, nb, p, hk)) return p->l;
        } else {
            p->seg++;
        }
        early_next(nb, j, p);
        if (!particle_cast(w, tally, p, hk)) return p->l;
    }
}

/* Path i of at most j reflections on the numbers of nb, heard by hk if
   not NULL (qr_trace_path); returns the reflections it made. Inline, and
   called with a constant NULL hook by trace_path, so that the walk's own
   copy has no recording in it. */
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline int walk_path(const qrW_Walk *w, qrW_Tally *tally, Numbers *nb, int j,
                            uint64_t i, Hook *hk)
{
    Particle p;
    tally->zero = 0;  /* deposits follow */
    particle_start(w, nb->v, j, &p, hk);
    if (!w->absorb)
        return paper_arrive(w, tally, nb, j, i, &p, hk) ? paper_walk(w, tally, nb, j, i, &p, hk)
                                                         : p.l;
    early_next(nb, j, &p);
    return particle_cast(w, tally, &p, hk) ? absorb_walk(w, tally, nb, j, i, &p, hk) : p.l;
}

/* A continuation: the particle as it arrived where a smaller N stopped it,
   its deposits made then, goes on as the walk would have gone. */
static int walk_from(const qrW_Walk *w, qrW_Tally *tally, Numbers *nb, int j, uint64_t i,
                     const qr_Stop *from)
{
    Particle p;
    tally->zero = 0;
    memcpy(p.power, from->power, sizeof p.power);
    memcpy(p.d, from->d, sizeof p.d);
    p.tri = p.hit.tri = from->tri;
    p.hit.b1 = from->b[0];
    p.hit.b2 = from->b[1];
    p.prod = from->survival;
    p.l = from->reflections;
    p.seg = from->segment;
    p.have_next = 0;
    if (w->absorb) return absorb_walk(w, tally, nb, j, i, &p, NULL);
    particle_surface(w, &p);  /* the paper's stop: at a diffuse hit */
    const qrW_Spec *sp = spec_of(w, &p);
    if (sp) diffuse_branch(w, sp, &p);
    return paper_walk(w, tally, nb, j, i, &p, NULL);
}

static int trace_path(const qrW_Walk *w, qrW_Tally *tally, Numbers *nb, int j,
                      uint64_t i)
{
    return walk_path(w, tally, nb, j, i, NULL);
}

/* The numbers of path i into v: the first dims of the Halton vector of
   index i + first, or outputs i * QR_MAX_DIMS + 1 .. of the drand48
   stream; returns the stream's state after them (random). */
static uint64_t path_numbers(const qrW_Walk *w, qrH_Vector *h, double *v,
                             uint64_t i, int dims)
{
    uint64_t x = 0;
    if (w->opt->sequence != QR_SEQ_RANDOM) {
        qrH_seek(h, i + w->halton.first, dims);
        qrH_values(h, v);
    } else {
        x = qrH_lcg_skip(qrH_lcg_seed(w->opt->seed), i * QR_MAX_DIMS);
        for (int d = 0; d < dims; d++) v[d] = qrH_lcg_next(&x);
    }
    return x;
}

static void deeper(qrW_Tally *t, int made)
{
    if (made > t->deepest) t->deepest = made;
}

int qrW_trace_stop(const qrW_Walk *w, qrW_Tally *t, const qr_Stop *st)
{
    uint64_t i = st->path;
    int j = QR_MAX_REFLECTIONS;
    if (!w->absorb && (j = qrW_range_of(w->ranges, w->nranges, i)) < 0)
        return -1;  /* the schedule's j for path i at this N, or never traced */
    /* Its numbers from 2l + 4 on, computed as they are needed (number_at):
       drand48's stream where the path's block has them. */
    Numbers nb = {NULL, 0, i + w->halton.first, 0};
    if (w->opt->sequence == QR_SEQ_RANDOM)
        nb.lcg = qrH_lcg_skip(qrH_lcg_seed(w->opt->seed),
                              i * QR_MAX_DIMS + 2 * (uint64_t)st->reflections + 4);
    int made = walk_from(w, t, &nb, j, i, st);
    deeper(t, made);
    return made;
}

int qrW_numbers_max(const qrW_Walk *w)
{
    return w->absorb ? 2 * QR_MAX_REFLECTIONS + 4 : w->dims;
}

int qrW_trace_one(const qrW_Walk *w, qrW_Tally *t, qrW_Tally *scratch,
                  qrH_Vector *h, double *v, uint64_t i,
                  const qrW_Recorder *rec)
{
    int j = qrW_range_of(w->ranges, w->nranges, i), made;
    Hook hk = {rec, {0}};
    if (j < 0) return -1;  /* below the scheduler's end: never traced */
    uint64_t index = i + w->halton.first;  /* first is 0 but for -skip */
    if (!w->absorb) {
        Numbers nb = {v, 2 * j + 4, index, path_numbers(w, h, v, i, 2 * j + 4)};
        made = walk_path(w, t, &nb, j, i, &hk);
    } else if (rec && rec->ncoords < 0) {
        /* Its numbers not told (the particle cloud): traced once, the
           deeper numbers computed as needed, as in the bulk walk. */
        Numbers nb = {v, w->dims, index, path_numbers(w, h, v, i, w->dims)};
        made = walk_path(w, t, &nb, QR_MAX_REFLECTIONS, i, &hk);
    } else {
        /* Every number it may use, then the path once unheard, to
           learn how many it uses, then heard. */
        int all = qrW_numbers_max(w);
        Numbers nb = {v, w->dims, index, path_numbers(w, h, v, i, w->dims)};
        for (int d = w->dims; d < all; d++) v[d] = number_at(w, &nb, d);
        nb.have = all;
        made = walk_path(w, scratch, &nb, QR_MAX_REFLECTIONS, i, NULL);
        qrW_Recorder told = *rec;
        told.ncoords = 2 * made + 4;
        hk.rec = &told;
        made = walk_path(w, t, &nb, QR_MAX_REFLECTIONS, i, &hk);
    }
    deeper(t, made);
    return made;
}

void qrW_trace_range(const qrW_Walk *w, qrW_Tally *t, qrH_Vector *h,
                     double *v, uint64_t begin, uint64_t end, int j)
{
    int dims = 2 * j + 4, cap = w->absorb ? QR_MAX_REFLECTIONS : j;
    if (w->opt->sequence != QR_SEQ_RANDOM) {
        uint64_t first = w->halton.first;
        qrH_seek(h, begin + first, dims);
        qrH_values(h, v);
        for (uint64_t i = begin; i < end; i++) {
            Numbers nb = {v, dims, i + first, 0};
            deeper(t, trace_path(w, t, &nb, cap, i));
            qrH_step(h, v);
        }
    } else {
        for (uint64_t i = begin; i < end; i++) {
            Numbers nb = {v, dims, i, path_numbers(w, h, v, i, dims)};
            deeper(t, trace_path(w, t, &nb, cap, i));
        }
    }
}
