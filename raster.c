/* raster.c - the picture of a solution: a software rasterizer that draws
   every element Gouraud-shaded with its radiance L, as the paper shows its
   results (figures 3 to 5 of [Kel96]).

   Pipeline: vertex colours (area-weighted means of L over the elements that
   meet at a vertex, of the same material and with normals within the
   crease angle), a perspective camera, clipping in camera space against the
   near plane and a guard band around the view, then scan conversion in
   fixed point: vertices are snapped to 1/256 pixel and the edge functions
   are exact integers, so two triangles that share an edge compute exactly
   opposite values on it and the top-left rule gives each pixel centre on
   the edge to exactly one of them. Colours are interpolated perspective-
   correctly (c/z and 1/z are linear in screen space); the depth buffer
   keeps the largest 1/z. Both sides of every element are drawn.

   Invariants: a qrR_Raster's buffers hold width * height pixels, rows
   top-down; depth 0 means nothing drawn (1/z > 0 for all that is). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

#define SUB 256            /* sub-pixel steps per pixel */
#define GUARD 2.0          /* pixels of guard band beyond the image edge */
#define MAX_GROUP 256      /* larger vertex groups are not smoothed */

/* ---- Vertex colours ------------------------------------------------------ */

typedef struct Corner {
    const double *p;       /* the corner's position */
    size_t e;              /* element */
    int k;                 /* corner 0..2 */
} Corner;

static int cmp_corner(const void *a, const void *b)
{
    const double *p = ((const Corner *)a)->p, *q = ((const Corner *)b)->p;
    for (int k = 0; k < 3; k++)
        if (p[k] != q[k]) return p[k] < q[k] ? -1 : 1;
    /* Equal positions: keep the order of the elements, for determinism. */
    size_t x = ((const Corner *)a)->e * 3 + (size_t)((const Corner *)a)->k;
    size_t y = ((const Corner *)b)->e * 3 + (size_t)((const Corner *)b)->k;
    return (x > y) - (x < y);
}

/* col[3 e + k] = the colour of corner k of element e: value[e] (L if
   value is NULL), or with flat = 0 the area-weighted mean of value over the
   elements that meet there, of the same material and kind[e] (if given),
   with normals within the crease angle. */
int qrR_vertex_values(const qr_Solution *sol, int flat, double crease,
                      const double (*value)[3], const unsigned char *kind,
                      float (*col)[3])
{
    size_t n = sol->nelements * 3;
#define VALUE(e) (value ? value[e] : sol->elements[e].L)
    for (size_t e = 0; e < sol->nelements; e++)
        for (int k = 0; k < 3; k++)
            for (int c = 0; c < 3; c++)
                col[3 * e + k][c] = (float)VALUE(e)[c];
    if (flat || n == 0) return QR_OK;

    Corner *cs = QR_MALLOC(n * sizeof *cs);
    double (*nrm)[3] = QR_MALLOC(sol->nelements * sizeof *nrm);
    if (!cs || !nrm) {
        QR_FREE(cs);
        QR_FREE(nrm);
        return QR_ENOMEM;
    }
    for (size_t e = 0; e < sol->nelements; e++) {
        const qr_Element *el = &sol->elements[e];
        qrU_unit_normal(el->p[0], el->p[1], el->p[2], nrm[e]);
        for (int k = 0; k < 3; k++)
            cs[3 * e + k] = (Corner){sol->elements[e].p[k], e, k};
    }
    qsort(cs, n, sizeof *cs, cmp_corner);
    double cosc = cos(crease * 3.14159265358979323846 / 180);
    for (size_t g = 0; g < n;) {
        size_t h = g + 1;
        while (h < n && cs[h].p[0] == cs[g].p[0] && cs[h].p[1] == cs[g].p[1] &&
               cs[h].p[2] == cs[g].p[2])
            h++;
        for (size_t a = g; h - g <= MAX_GROUP && a < h; a++) {
            const qr_Element *ea = &sol->elements[cs[a].e];
            double sum[3] = {0, 0, 0}, area = 0;
            for (size_t b = g; b < h; b++) {
                const qr_Element *eb = &sol->elements[cs[b].e];
                const double *na = nrm[cs[a].e], *nb = nrm[cs[b].e];
                if (eb->material != ea->material ||
                    (kind && kind[cs[a].e] != kind[cs[b].e]) ||
                    na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2] < cosc)
                    continue;
                for (int c = 0; c < 3; c++) sum[c] += eb->area * VALUE(cs[b].e)[c];
                area += eb->area;
            }
            if (area > 0)
                for (int c = 0; c < 3; c++)
                    col[3 * cs[a].e + (size_t)cs[a].k][c] = (float)(sum[c] / area);
        }
        g = h;
    }
#undef VALUE
    QR_FREE(cs);
    QR_FREE(nrm);
    return QR_OK;
}

int qrR_vertex_colours(const qr_Solution *sol, int flat, double crease,
                      float (*col)[3])
{
    return qrR_vertex_values(sol, flat, crease, NULL, NULL, col);
}

/* ---- Camera ---------------------------------------------------------------- */

int qrR_view_init(qrR_View *v, const qr_Camera *cam, double znear)
{
    for (int k = 0; k < 3; k++) v->f[k] = cam->at[k] - cam->eye[k];
    memcpy(v->eye, cam->eye, sizeof v->eye);
    qrU_cross3(v->f, cam->up, v->r);
    if (qrU_normalize3(v->f) || qrU_normalize3(v->r) || !(cam->fov > 0 && cam->fov < 180))
        return -1;
    qrU_cross3(v->r, v->f, v->u);
    v->width = cam->width;
    v->height = cam->height;
    v->scale = 0.5 * cam->height / tan(cam->fov * 3.14159265358979323846 / 360);
    v->kx = (0.5 * cam->width + GUARD) / v->scale;
    v->ky = (0.5 * cam->height + GUARD) / v->scale;
    v->znear = znear;
    return 0;
}

/* The default camera for the box lo .. hi (qr_camera_default). */
static qr_Camera camera_for_box(const double lo[3], const double hi[3],
                                int width, int height, double fov)
{
    qr_Camera c;
    double aspect = (double)width / height, hx = (hi[0] - lo[0]) / 2,
           hy = (hi[1] - lo[1]) / 2, hz = (hi[2] - lo[2]) / 2;
    memset(&c, 0, sizeof c);
    c.fov = fov;
    c.width = width;
    c.height = height;
    for (int m = 0; m < 3; m++) c.at[m] = c.eye[m] = (lo[m] + hi[m]) / 2;
    double d = fmax(hy, hx / aspect) / tan(c.fov * 3.14159265358979323846 / 360);
    c.eye[2] -= fmax(d + hz, 1e-9 + hz);  /* 1e-9: a flat scene seen from a point */
    c.up[1] = 1;
    return c;
}

static void box_add(double lo[3], double hi[3], const double p[3])
{
    for (int m = 0; m < 3; m++) {
        lo[m] = fmin(lo[m], p[m]);
        hi[m] = fmax(hi[m], p[m]);
    }
}

qr_Camera qr_camera_default(const qr_Solution *sol, int width, int height,
                            double fov)
{
    double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL,
                                                            -HUGE_VAL};
    for (size_t e = 0; e < sol->nelements; e++)
        for (int k = 0; k < 3; k++) box_add(lo, hi, sol->elements[e].p[k]);
    if (sol->nelements == 0)
        for (int m = 0; m < 3; m++) lo[m] = -1, hi[m] = 1;
    return camera_for_box(lo, hi, width, height, fov);
}

int qr_render_check(const qr_RenderOptions *opt, qr_Error *err)
{
    const qr_Camera *c = &opt->camera;
    int aa = opt->aa < 1 ? 1 : opt->aa;
    if (c->width == 0) return QR_OK;  /* the default camera, made to fit */
    if (c->width < 1 || c->height < 1 || c->width > QR_MAX_IMAGE ||
        c->height > QR_MAX_IMAGE || aa > 16)
        return qrU_error(err, QR_EINPUT, "image size %dx%d with --aa %d is not "
                         "in 1 .. %d per side (--aa 1 .. 16)", c->width,
                         c->height, aa, QR_MAX_IMAGE);
    double samples = (double)c->width * aa * ((double)c->height * aa);
    if (samples > QR_MAX_SAMPLES)
        return qrU_error(err, QR_EINPUT, "image size %dx%d with --aa %d is %.0f "
                         "samples, %.1f GB of frame; the limit is %d samples",
                         c->width, c->height, aa, samples, samples * 20 / 1e9,
                         QR_MAX_SAMPLES);
    double f[3], r[3];
    for (int k = 0; k < 3; k++) f[k] = c->at[k] - c->eye[k];
    qrU_cross3(f, c->up, r);
    if (!(qrU_dot3(f, f) > 0) || !isfinite(qrU_dot3(f, f)))
        return qrU_error(err, QR_EINPUT, "the camera looks nowhere: eye and at "
                         "are the same point");
    if (!(qrU_dot3(r, r) > 0) || !isfinite(qrU_dot3(r, r)))
        return qrU_error(err, QR_EINPUT, "the camera's up (%g,%g,%g) is along "
                         "its view direction (or zero)", c->up[0], c->up[1],
                         c->up[2]);
    if (!(c->fov > 0 && c->fov < 180))
        return qrU_error(err, QR_EINPUT, "the field of view %g is not in "
                         "(0, 180) degrees", c->fov);
    return QR_OK;
}

/* ---- Scan conversion -------------------------------------------------------- */

typedef struct CVert {
    double x, y, z;        /* camera space, z along the view */
    float c[3];
    double t[2];           /* texture coordinates */
} CVert;

/* Clips polygon in[0..n-1] to a.x + b.y + c.z + d >= 0; returns the count.
   An edge's crossing is computed from its inside end to its outside end, so
   the triangles that share the edge get the same bits. */
static int clip(const CVert *in, int n, CVert *out, double a, double b, double c,
                double d)
{
    int m = 0;
    for (int i = 0; i < n; i++) {
        const CVert *p = &in[i], *q = &in[(i + 1) % n];
        double dp = a * p->x + b * p->y + c * p->z + d;
        double dq = a * q->x + b * q->y + c * q->z + d;
        if (dp >= 0) out[m++] = *p;
        if ((dp >= 0) != (dq >= 0)) {
            const CVert *s = dp >= 0 ? p : q, *o = dp >= 0 ? q : p;
            double ds = dp >= 0 ? dp : dq, dout = dp >= 0 ? dq : dp;
            double t = ds / (ds - dout);
            CVert *r = &out[m++];
            r->x = s->x + t * (o->x - s->x);
            r->y = s->y + t * (o->y - s->y);
            r->z = s->z + t * (o->z - s->z);
            for (int k = 0; k < 3; k++)
                r->c[k] = (float)(s->c[k] + t * (o->c[k] - s->c[k]));
            for (int k = 0; k < 2; k++) r->t[k] = s->t[k] + t * (o->t[k] - s->t[k]);
        }
    }
    return m;
}

typedef struct SVert {
    int64_t x, y;          /* fixed point, SUB per pixel */
    double iz;             /* 1/z */
    double cz[3];          /* colour / z */
    double tz[2];          /* texture coordinates / z */
} SVert;

static int64_t edge(const SVert *a, const SVert *b, int64_t px, int64_t py)
{
    return (b->x - a->x) * (py - a->y) - (b->y - a->y) * (px - a->x);
}

/* Top-left rule for y-down screens with positive area: a top edge runs
   horizontally to the right, a left edge runs upwards. */
static int64_t bias(const SVert *a, const SVert *b)
{
    int64_t dx = b->x - a->x, dy = b->y - a->y;
    return (dy < 0 || (dy == 0 && dx > 0)) ? 0 : -1;
}

/* The texture coordinates at the point (cx, cy) of the plane of v0, v1,
   v2, perspective-correct: (u/z, v/z) and 1/z are linear on the screen. */
static void uv_at(const SVert *v0, const SVert *v1, const SVert *v2,
                  int64_t area, int64_t cx, int64_t cy, double uv[2])
{
    double l0 = (double)edge(v1, v2, cx, cy) / (double)area,
           l1 = (double)edge(v2, v0, cx, cy) / (double)area, l2 = 1 - l0 - l1;
    double iz = l0 * v0->iz + l1 * v1->iz + l2 * v2->iz;
    for (int k = 0; k < 2; k++)
        uv[k] = (l0 * v0->tz[k] + l1 * v1->tz[k] + l2 * v2->tz[k]) / iz;
}

/* The modulating texture of a pixel ([Kel96] section 5): the interpolated
   incident term B = E / pi times rho(x) = Kd T(u, v), plus Le(x). The
   texel footprint, the larger of the steps in (u, v) to the next pixel
   across and down, picks the pyramid levels. */
static void shade(const qrR_Shade *sh, const SVert *v0, const SVert *v1,
                  const SVert *v2, int64_t area, int64_t cx, int64_t cy,
                  const double b[3], float out[3])
{
    double uv[2], ux[2], uy[2], kd[3], ke[3];
    uv_at(v0, v1, v2, area, cx, cy, uv);
    uv_at(v0, v1, v2, area, cx + SUB, cy, ux);
    uv_at(v0, v1, v2, area, cx, cy + SUB, uy);
    for (int m = 0; m < 2; m++) {
        const qr_Texture *t = m ? sh->ke_tex : sh->kd_tex;
        const qr_TexMap *map = m ? sh->ke_map : sh->kd_map;
        const double *plain = m ? sh->ke : sh->kd;
        double *dst = m ? ke : kd, tv[3] = {1, 1, 1};
        if (t) {
            double du = fmax(fabs(ux[0] - uv[0]), fabs(uy[0] - uv[0])) * t->width * fabs(map->s[0]),
                   dv = fmax(fabs(ux[1] - uv[1]), fabs(uy[1] - uv[1])) * t->height * fabs(map->s[1]);
            qrT_sample_lod(t, map, uv[0], uv[1], fmax(du, dv), tv);
        }
        for (int c = 0; c < 3; c++) dst[c] = plain[c] * tv[c];
    }
    for (int c = 0; c < 3; c++) out[c] = (float)(b[c] * kd[c] + ke[c]);
}

static void fill(qrR_Raster *r, SVert v0, SVert v1, SVert v2, const qrR_Shade *sh)
{
    int64_t area = edge(&v0, &v1, v2.x, v2.y);
    if (area == 0) return;
    if (area < 0) {  /* the back side: drawn the same, wound the other way */
        SVert t = v1;
        v1 = v2;
        v2 = t;
        area = -area;
    }
    int64_t xmin = v0.x, xmax = v0.x, ymin = v0.y, ymax = v0.y;
    const SVert *vs[3] = {&v0, &v1, &v2};
    for (int k = 1; k < 3; k++) {
        if (vs[k]->x < xmin) xmin = vs[k]->x;
        if (vs[k]->x > xmax) xmax = vs[k]->x;
        if (vs[k]->y < ymin) ymin = vs[k]->y;
        if (vs[k]->y > ymax) ymax = vs[k]->y;
    }
    /* Pixel px's centre is at (px + 1/2) SUB. */
    long x0 = (long)((xmin - SUB / 2 + SUB - 1) / SUB), x1 = (long)((xmax - SUB / 2) / SUB);
    long y0 = (long)((ymin - SUB / 2 + SUB - 1) / SUB), y1 = (long)((ymax - SUB / 2) / SUB);
    if (xmin < SUB / 2) x0 = 0;
    if (ymin < SUB / 2) y0 = 0;
    if (x1 > r->width - 1) x1 = r->width - 1;
    if (y1 > r->height - 1) y1 = r->height - 1;
    int64_t b0 = bias(&v1, &v2), b1 = bias(&v2, &v0), b2 = bias(&v0, &v1);
    for (long py = y0; py <= y1; py++) {
        int64_t cy = (int64_t)py * SUB + SUB / 2;
        for (long px = x0; px <= x1; px++) {
            int64_t cx = (int64_t)px * SUB + SUB / 2;
            int64_t e0 = edge(&v1, &v2, cx, cy), e1 = edge(&v2, &v0, cx, cy),
                    e2 = edge(&v0, &v1, cx, cy);
            if (e0 + b0 < 0 || e1 + b1 < 0 || e2 + b2 < 0) continue;
            size_t i = (size_t)py * (size_t)r->width + (size_t)px;
            if (r->count) r->count[i]++;
            double l0 = (double)e0 / (double)area, l1 = (double)e1 / (double)area,
                   l2 = 1 - l0 - l1;
            double iz = l0 * v0.iz + l1 * v1.iz + l2 * v2.iz;
            if (!(iz > r->depth[i])) continue;
            r->depth[i] = iz;
            double b[3];
            for (int c = 0; c < 3; c++)
                b[c] = (l0 * v0.cz[c] + l1 * v1.cz[c] + l2 * v2.cz[c]) / iz;
            if (!sh) {
                for (int c = 0; c < 3; c++) r->rgb[3 * i + c] = (float)b[c];
                continue;
            }
            shade(sh, &v0, &v1, &v2, area, cx, cy, b, &r->rgb[3 * i]);
        }
    }
}

void qrR_triangle_shaded(qrR_Raster *r, const qrR_View *v, const double p[3][3],
                         const float col[3][3], const qrR_Shade *sh)
{
    CVert a[9], b[9];
    for (int k = 0; k < 3; k++) {
        double d[3] = {p[k][0] - v->eye[0], p[k][1] - v->eye[1],
                       p[k][2] - v->eye[2]};
        a[k].x = qrU_dot3(d, v->r);
        a[k].y = qrU_dot3(d, v->u);
        a[k].z = qrU_dot3(d, v->f);
        memcpy(a[k].c, col[k], sizeof a[k].c);
        a[k].t[0] = sh ? sh->uv[k][0] : 0;
        a[k].t[1] = sh ? sh->uv[k][1] : 0;
    }
    /* The near plane, then the guard band's four sides: |x| <= kx z. */
    int n = clip(a, 3, b, 0, 0, 1, -v->znear);
    n = clip(b, n, a, -1, 0, v->kx, 0);
    n = clip(a, n, b, 1, 0, v->kx, 0);
    n = clip(b, n, a, 0, -1, v->ky, 0);
    n = clip(a, n, b, 0, 1, v->ky, 0);
    if (n < 3) return;
    SVert s[9];
    for (int k = 0; k < n; k++) {
        double iz = 1 / b[k].z;
        s[k].x = llround((0.5 * v->width + v->scale * b[k].x * iz) * SUB);
        s[k].y = llround((0.5 * v->height - v->scale * b[k].y * iz) * SUB);
        s[k].iz = iz;
        for (int c = 0; c < 3; c++) s[k].cz[c] = b[k].c[c] * iz;
        for (int c = 0; c < 2; c++) s[k].tz[c] = b[k].t[c] * iz;
    }
    for (int k = 1; k + 1 < n; k++) fill(r, s[0], s[k], s[k + 1], sh);
}

void qrR_triangle(qrR_Raster *r, const qrR_View *v, const double p[3][3],
                  const float col[3][3])
{
    qrR_triangle_shaded(r, v, p, col, NULL);
}

int qrR_init(qrR_Raster *r, int width, int height, int count)
{
    size_t n = (size_t)width * (size_t)height;
    memset(r, 0, sizeof *r);
    r->width = width;
    r->height = height;
    r->rgb = qrU_calloc(3 * n + 1, sizeof *r->rgb);
    r->depth = qrU_calloc(n + 1, sizeof *r->depth);
    r->count = count ? qrU_calloc(n + 1, sizeof *r->count) : NULL;
    if (!r->rgb || !r->depth || (count && !r->count)) {
        qrR_free(r);
        return QR_ENOMEM;
    }
    return QR_OK;
}

void qrR_free(qrR_Raster *r)
{
    QR_FREE(r->rgb);
    QR_FREE(r->depth);
    QR_FREE(r->count);
    memset(r, 0, sizeof *r);
}

/* ---- Rendering a solution ----------------------------------------------------- */

qr_RenderOptions qr_render_options_default(void)
{
    qr_RenderOptions o;
    memset(&o, 0, sizeof o);
    o.aa = 1;
    o.crease = 30;
    o.display = 1;
    return o;
}

/* The log-average exposure (qr_auto_exposure) of n pixels of rgb. */
static double exposure_of(const float *rgb, size_t n)
{
    double sum = 0;
    size_t count = 0;
    for (size_t i = 0; i < n; i++) {
        const float *p = &rgb[3 * i];
        double y = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
        if (y > 0) {
            sum += log(y);
            count++;
        }
    }
    return count ? log2(0.18 / exp(sum / (double)count)) : 0;
}

/* Each pixel of img the mean of its aa x aa samples in the frame r; with
   limit > 0, of the samples clamped to [0, limit] first (the display's
   range at the exposure: what a pixel shows is the mean of what its
   samples would show, so a lamp's edge is a ramp, not a stair). */
static void box_filter(const qrR_Raster *r, int aa, double limit, qr_Image *img)
{
    for (int y = 0; y < img->height; y++)
        for (int x = 0; x < img->width; x++)
            for (int c = 0; c < 3; c++) {
                double s = 0;
                for (int j = 0; j < aa; j++)
                    for (int i = 0; i < aa; i++) {
                        double v = r->rgb[3 * ((size_t)(y * aa + j) * (size_t)r->width +
                                               (size_t)(x * aa + i)) + (size_t)c];
                        s += limit > 0 && v > limit ? limit : v;
                    }
                img->rgb[3 * ((size_t)y * (size_t)img->width + (size_t)x) +
                         (size_t)c] = (float)(s / (aa * aa));
            }
}

/* Where nothing was drawn, the sky's radiance if the sample's ray looks
   above its horizon (qr_Outside: a scene lit by the sky shows it through
   its openings, as the final pass does); else it stays 0. */
static void sky_behind(qrR_Raster *r, const qrR_View *v, const qr_Outside *o)
{
    double up[3];
    if (!(o->sky[0] > 0 || o->sky[1] > 0 || o->sky[2] > 0)) return;
    qrO_sky_up(o, up);
    for (int y = 0; y < r->height; y++)
        for (int x = 0; x < r->width; x++) {
            size_t i = (size_t)y * (size_t)r->width + (size_t)x;
            double fx = (x + 0.5 - 0.5 * r->width) / v->scale,
                   fy = (0.5 * r->height - y - 0.5) / v->scale, above = 0;
            for (int k = 0; k < 3; k++) above += (v->f[k] + fx * v->r[k] + fy * v->u[k]) * up[k];
            if (r->depth[i] == 0 && above > 0)
                for (int c = 0; c < 3; c++) r->rgb[3 * i + (size_t)c] = (float)o->sky[c];
        }
}

/* Whether opt->scene is the scene sol was solved from: every element's
   triangle and material in range and as the scene has them. */
static int scene_matches(const qr_Scene *s, const qr_Solution *sol)
{
    for (size_t e = 0; e < sol->nelements; e++) {
        const qr_Element *el = &sol->elements[e];
        if (el->tri < 0 || (size_t)el->tri >= s->ntriangles ||
            s->triangles[el->tri].material != el->material)
            return 0;
    }
    return 1;
}

/* The textured elements' shading (qrR_Shade), their incident term B = Phi
   / (pi A) in value (the others keep L), kind 1 for them; *any if there is
   one. Elements are in runs of K^2 a triangle (qr_Solution). */
static int textured_elements(const qr_Scene *s, const qr_Solution *sol,
                             qrR_Shade **shade_out, double (**value)[3],
                             unsigned char **kind, int *any)
{
    size_t n = sol->nelements + 1;
    qrR_Shade *sh = QR_MALLOC(n * sizeof *sh);
    double (*val)[3] = QR_MALLOC(n * sizeof *val);
    unsigned char *kd = qrU_calloc(n, 1);
    *any = 0;
    if (!sh || !val || !kd) {
        QR_FREE(sh);
        QR_FREE(val);
        QR_FREE(kd);
        return QR_ENOMEM;
    }
    for (size_t e0 = 0, e1; e0 < sol->nelements; e0 = e1) {
        int32_t t = sol->elements[e0].tri;
        for (e1 = e0; e1 < sol->nelements && sol->elements[e1].tri == t; e1++) {}
        uint32_t K = (uint32_t)llround(sqrt((double)(e1 - e0)));
        const qr_Material *m = &s->materials[s->triangles[t].material];
        double uv[3][2], uv2[3][2];
        const qr_Texture *tkd = qrT_map(s, (size_t)t, &m->kd_map, uv);
        const qr_Texture *tke = qrT_map(s, (size_t)t, &m->ke_map, uv2);
        for (size_t e = e0; e < e1; e++) {
            const qr_Element *el = &sol->elements[e];
            memcpy(val[e], el->L, sizeof val[e]);
            if (!tkd && !tke) continue;
            double b[3][2];
            qrE_bary(K, e - e0, b);
            for (int k = 0; k < 3; k++)
                qrT_at((const double(*)[2])(tkd ? uv : uv2), b[k][0], b[k][1], sh[e].uv[k]);
            sh[e].kd_tex = tkd;
            sh[e].ke_tex = tke;
            sh[e].kd_map = &m->kd_map;
            sh[e].ke_map = &m->ke_map;
            memcpy(sh[e].kd, m->kd, sizeof sh[e].kd);
            memcpy(sh[e].ke, m->ke, sizeof sh[e].ke);
            for (int c = 0; c < 3; c++)
                val[e][c] = el->area > 0 ? el->phi[c] / (3.14159265358979323846 * el->area) : 0;
            kd[e] = 1;
            *any = 1;
        }
    }
    *shade_out = sh;
    *value = val;
    *kind = kd;
    return QR_OK;
}

int qr_render(qr_Image **out, const qr_Solution *sol,
              const qr_RenderOptions *opt, qr_Error *err)
{
    qr_Camera cam = opt->camera;
    int aa = opt->aa < 1 ? 1 : opt->aa;
    *out = NULL;
    if (cam.width == 0) cam = qr_camera_default(sol, 512, 512, 40);
    qr_RenderOptions checked = *opt;
    checked.camera = cam;
    int rc = qr_render_check(&checked, err);
    if (rc != QR_OK) return rc;
    if (opt->scene && !scene_matches(opt->scene, sol))
        return qrU_error(err, QR_EINPUT, "%s: not the scene of this solution "
                         "(its triangles or materials differ)", opt->scene->name);
    qr_Camera big = cam;
    big.width *= aa;
    big.height *= aa;

    /* The near plane: a millionth of the scene's size, past the eye. */
    double diag = 0;
    for (size_t e = 0; e < sol->nelements; e++)
        for (int m = 0; m < 3; m++)
            diag = fmax(diag, fabs(sol->elements[e].p[0][m] - cam.eye[m]));
    qrR_View view;
    if (qrR_view_init(&view, &big, fmax(diag, 1e-300) * 1e-6) != 0)
        return qrU_error(err, QR_EINPUT, "the camera is degenerate (eye = at, "
                         "up along the view, or a field of view outside 0..180)");

    float (*col)[3] = QR_MALLOC((3 * sol->nelements + 1) * sizeof *col);
    qrR_Shade *sh = NULL;
    double (*value)[3] = NULL;
    unsigned char *kind = NULL;
    int any = 0;
    qrR_Raster r;
    memset(&r, 0, sizeof r);
    qr_Image *img = qrU_calloc(1, sizeof *img);
    rc = !col || !img ? QR_ENOMEM : QR_OK;
    if (rc == QR_OK && opt->scene)
        rc = textured_elements(opt->scene, sol, &sh, &value, &kind, &any);
    if (rc == QR_OK)
        rc = qrR_vertex_values(sol, opt->flat, opt->crease,
                               any ? (const double(*)[3])value : NULL,
                               any ? kind : NULL, col);
    if (rc == QR_OK) rc = qrR_init(&r, big.width, big.height, 0);
    if (rc == QR_OK) {
        for (size_t e = 0; e < sol->nelements; e++)
            qrR_triangle_shaded(&r, &view, (const double(*)[3])sol->elements[e].p,
                                (const float(*)[3])col[3 * e],
                                any && kind[e] ? &sh[e] : NULL);
        if (opt->walk) sky_behind(&r, &view, &opt->walk->outside);
        img->width = cam.width;
        img->height = cam.height;
        img->rgb = qrU_calloc((size_t)cam.width * (size_t)cam.height * 3 + 1,
                              sizeof *img->rgb);
        if (!img->rgb) rc = QR_ENOMEM;
    }
    QR_FREE(col);
    QR_FREE(sh);
    QR_FREE(value);
    QR_FREE(kind);
    if (rc != QR_OK) {
        qrR_free(&r);
        qr_image_free(img);
        return qrU_error(err, QR_ENOMEM, "out of memory rendering %dx%d",
                         big.width, big.height);
    }
    qrR_resolve(&r, aa, opt, img);
    qrR_free(&r);
    *out = img;
    return QR_OK;
}

void qrR_resolve(const qrR_Raster *r, int aa, const qr_RenderOptions *opt, qr_Image *img)
{
    /* Box-filter the aa x aa samples of each pixel: with display, as the
       display shows them, clamped at the exposure's white. */
    double limit = 0;
    if (opt->display && aa > 1) {
        img->stops = opt->have_exposure ? opt->exposure
                   : exposure_of(r->rgb, (size_t)r->width * (size_t)r->height);
        img->display = 1;
        limit = exp2(-img->stops);
    }
    box_filter(r, aa, limit, img);
}

double qr_auto_exposure(const qr_Image *img)
{
    return exposure_of(img->rgb, (size_t)img->width * (size_t)img->height);
}
