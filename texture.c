/* texture.c - textures: an image file decoded to linear RGB (PNG by png.c,
   JPEG by jpeg.c, TGA, PNM and PFM by ppm.c), its mip pyramid, and the
   lookups of the walk, the element means and the rasterizer ([Kel96]
   section 5: rho(x) = rho_k T_k(x), Le(x) = Le_k T_k(x)).

   Values. An image of at most 8 bits a sample (PNG of 1 to 8 bits, palette
   PNG, PNM of maxval <= 255) holds sRGB codes: decoded to linear with the
   curve of IEC 61966-2-1. 16-bit PNG and PNM samples (code / 65535, or
   / maxval) and PFM floats are taken as stored, linear. Grey is put in all
   three channels; alpha is dropped.

   Lookups. Texture coordinates (u, v) are OBJ's: v up, so row 0 of the
   image (its top) is at v = 1. A map's -o and -s options move them first,
   (o + s u, o' + s' v). Texel (i, j) is centred at ((i + 1/2) / w, 1 -
   (j + 1/2) / h); between centres the value is bilinear, and outside [0,1]
   it repeats (or, with -clamp on, the coordinate is clamped to [0,1]). The
   bilinear blend is a + (b - a) f, so a texture of constant value gives
   that value exactly, at every point and in every mean.

   The pyramid: level l + 1 box-filters level l by two in each direction
   (integer ranges, so an odd extent's last texel joins its neighbour's
   box), down to 1 x 1. The walk reads level 0 only; the rasterizer chooses
   two levels by a pixel's footprint and blends them (trilinear).

   Means (qrT_mean, for rho_bar and the table's rho and Le): the integral
   of the bilinear interpolant over the uv triangle, exactly: the triangle
   is cut along the lines between texel centres into pieces on each of
   which the interpolant is one bilinear polynomial, and each piece is
   integrated by a rule exact for degree 2. */
#include <math.h>
#include <string.h>

#include "qr_internal.h"

/* The linear value of an sRGB code in [0, 1] (IEC 61966-2-1). */
static double srgb_decode(double s)
{
    return s <= 0.04045 ? s / 12.92 : pow((s + 0.055) / 1.055, 2.4);
}

void qrT_free(qr_Texture *t)
{
    for (int l = 0; l < QR_TEX_LEVELS; l++) QR_FREE(t->level[l]);
    memset(t, 0, sizeof *t);
}

/* Levels 1 .. of the pyramid from level 0. */
static int build_pyramid(qr_Texture *t)
{
    t->levels = 1;
    while (t->levels < QR_TEX_LEVELS &&
           (t->lw[t->levels - 1] > 1 || t->lh[t->levels - 1] > 1)) {
        int l = t->levels, sw = t->lw[l - 1], sh = t->lh[l - 1];
        int w = sw > 1 ? sw / 2 : 1, h = sh > 1 ? sh / 2 : 1;
        const float *src = t->level[l - 1];
        float *dst = QR_MALLOC((size_t)w * (size_t)h * 3 * sizeof *dst);
        if (!dst) return QR_ENOMEM;
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++) {
                /* The box of source texels [x0, x1) x [y0, y1). */
                int x0 = x * sw / w, x1 = (x + 1) * sw / w;
                int y0 = y * sh / h, y1 = (y + 1) * sh / h;
                for (int c = 0; c < 3; c++) {
                    double s = 0;
                    for (int j = y0; j < y1; j++)
                        for (int i = x0; i < x1; i++)
                            s += src[3 * ((size_t)j * (size_t)sw + (size_t)i) + (size_t)c];
                    dst[3 * ((size_t)y * (size_t)w + (size_t)x) + (size_t)c] =
                        (float)(s / ((double)(x1 - x0) * (y1 - y0)));
                }
            }
        t->level[l] = dst;
        t->lw[l] = w;
        t->lh[l] = h;
        t->levels++;
    }
    return QR_OK;
}

/* Level 0 from n samples a pixel of maxval (0: floats), sRGB or not. */
static int from_samples(qr_Texture *t, int w, int h, int channels,
                        const float *f, const uint16_t *s, unsigned maxval,
                        int srgb)
{
    size_t n = (size_t)w * (size_t)h;
    float *v = QR_MALLOC(n * 3 * sizeof *v);
    if (!v) return QR_ENOMEM;
    /* An 8-bit code's linear value from a table: 256 pow calls, not n. */
    float table[256];
    for (unsigned k = 0; srgb && k <= maxval; k++)
        table[k] = (float)srgb_decode((double)k / maxval);
    for (size_t i = 0; i < n; i++)
        for (int c = 0; c < 3; c++) {
            /* Grey (1 or 2 channels) in all three. */
            size_t at = i * (size_t)channels + (size_t)(channels >= 3 ? c : 0);
            v[3 * i + (size_t)c] = f ? f[at]
                                 : srgb ? table[s[at]]
                                 : (float)((double)s[at] / maxval);
        }
    t->level[0] = v;
    t->lw[0] = t->width = w;
    t->lh[0] = t->height = h;
    t->srgb = srgb;
    return build_pyramid(t);
}

/* Level 0 from 8-bit sRGB codes, channels a pixel. */
static int from_codes8(qr_Texture *t, int w, int h, int channels, const unsigned char *v)
{
    size_t n = (size_t)w * (size_t)h * (size_t)channels;
    uint16_t *codes = QR_MALLOC(n * sizeof *codes + 1);
    if (!codes) return QR_ENOMEM;
    for (size_t k = 0; k < n; k++) codes[k] = v[k];
    int rc = from_samples(t, w, h, channels, NULL, codes, 255, 1);
    QR_FREE(codes);
    return rc;
}

int qrT_decode(qr_Texture *t, const unsigned char *data, size_t len,
               const char **why)
{
    memset(t, 0, sizeof *t);
    *why = NULL;
    int rc;
    if (len >= 8 && data[0] == 137 && data[1] == 'P' && data[2] == 'N' && data[3] == 'G') {
        qrN_Png png;
        rc = qrN_decode(data, len, &png, why);
        if (rc != QR_OK) return rc;
        rc = from_samples(t, png.width, png.height, png.channels, NULL, png.v,
                          png.maxval, png.maxval <= 255);
        qrN_free(&png);
    } else if (len >= 2 && data[0] == 'P') {
        qrP_Pnm pnm;
        rc = qrP_pnm_parse(data, len, &pnm, why);
        if (rc != QR_OK) return rc;
        /* PNM samples are floats already: as code / maxval, or sRGB. */
        uint16_t *codes = NULL;
        size_t n = (size_t)pnm.width * (size_t)pnm.height * (size_t)pnm.channels;
        if (!pnm.is_float) {
            codes = QR_MALLOC(n * sizeof *codes + 1);
            for (size_t k = 0; codes && k < n; k++) codes[k] = (uint16_t)pnm.v[k];
        }
        rc = pnm.is_float || codes
            ? from_samples(t, pnm.width, pnm.height, pnm.channels,
                           pnm.is_float ? pnm.v : NULL, codes, pnm.maxval,
                           !pnm.is_float && pnm.maxval <= 255)
            : QR_ENOMEM;
        QR_FREE(codes);
        qrP_pnm_free(&pnm);
    } else if (len >= 3 && data[0] == 0xFF && data[1] == 0xD8 && data[2] == 0xFF) {
        qrJ_Image jpg;
        rc = qrJ_decode(data, len, &jpg, why);
        if (rc != QR_OK) return rc;
        rc = from_codes8(t, jpg.width, jpg.height, jpg.channels, jpg.v);
        qrJ_free(&jpg);
    } else {
        qrP_Tga tga;  /* no magic: last, and a header that is none is no TGA */
        rc = qrP_tga_parse(data, len, &tga, why);
        if (rc != QR_OK && !strncmp(*why, "not a TGA", 9))
            *why = "not an image qmcrad reads (PNG, JPEG, TGA, PNM, PFM)";
        if (rc != QR_OK) return rc;
        rc = from_codes8(t, tga.width, tga.height, tga.channels, tga.v);
        qrP_tga_free(&tga);
    }
    if (rc == QR_ENOMEM) *why = "out of memory";
    if (rc != QR_OK) qrT_free(t);
    return rc;
}

/* ---- Lookups ------------------------------------------------------------ */

/* Texel coordinate along an extent of n texels for the coordinate a
   (already moved by the map): x in texel units with texel i centred at i +
   1/2, then the two texels to blend and the weight of the second. */
static void axis(double a, int n, int clamp, int *i0, int *i1, double *f)
{
    if (!(a == a)) a = 0;  /* NaN cannot come from a valid scene; be safe */
    if (clamp) a = a < 0 ? 0 : a > 1 ? 1 : a;
    else a -= floor(a);    /* in [0, 1]; 1 only by rounding */
    double x = a * n - 0.5, fl = floor(x);
    *f = x - fl;
    long i = (long)fl;
    if (clamp) {
        *i0 = i < 0 ? 0 : i > n - 1 ? n - 1 : (int)i;
        *i1 = i + 1 > n - 1 ? n - 1 : i + 1 < 0 ? 0 : (int)(i + 1);
    } else {
        *i0 = (int)((i % n + n) % n);
        *i1 = (*i0 + 1) % n;
    }
}

static double lerp(double a, double b, double f)
{
    return a + (b - a) * f;
}

/* Bilinear on level l at the map's (u, v). */
static void bilinear(const qr_Texture *t, int l, const qr_TexMap *m, double u,
                     double v, double out[3])
{
    int w = t->lw[l], h = t->lh[l], x0, x1, y0, y1;
    double fx, fy;
    axis(m->o[0] + m->s[0] * u, w, m->clamp, &x0, &x1, &fx);
    /* Rows top-down: v = 1 is row 0's top. */
    axis(1 - (m->o[1] + m->s[1] * v), h, m->clamp, &y0, &y1, &fy);
    const float *p = t->level[l];
    const float *a = p + 3 * ((size_t)y0 * (size_t)w + (size_t)x0),
                *b = p + 3 * ((size_t)y0 * (size_t)w + (size_t)x1),
                *c = p + 3 * ((size_t)y1 * (size_t)w + (size_t)x0),
                *d = p + 3 * ((size_t)y1 * (size_t)w + (size_t)x1);
    for (int k = 0; k < 3; k++)
        out[k] = lerp(lerp(a[k], b[k], fx), lerp(c[k], d[k], fx), fy);
}

void qrT_sample(const qr_Texture *t, const qr_TexMap *m, double u, double v,
                double out[3])
{
    bilinear(t, 0, m, u, v, out);
}

void qrT_sample_lod(const qr_Texture *t, const qr_TexMap *m, double u,
                    double v, double texels, double out[3])
{
    /* Level log2(texels): a pixel covering 2^l texels reads level l. */
    double lod = texels > 1 ? log2(texels) : 0;
    if (lod >= t->levels - 1) lod = t->levels - 1;
    int l = (int)lod;
    double f = lod - l, a[3], b[3];
    bilinear(t, l, m, u, v, a);
    if (f == 0 || l + 1 >= t->levels) {
        memcpy(out, a, sizeof a);
        return;
    }
    bilinear(t, l + 1, m, u, v, b);
    for (int k = 0; k < 3; k++) out[k] = lerp(a[k], b[k], f);
}

/* ---- The mean over a triangle ------------------------------------------------ */

/* A polygon of at most 10 corners in texel-centre coordinates (texel i
   centred at x = i), where the bilinear interpolant is one bilinear
   polynomial on each unit cell [i, i + 1] x [j, j + 1]. */
typedef struct Poly {
    int n;
    double p[10][2];
} Poly;

/* The part of in where lo <= coordinate axis <= hi. */
static void clip_band(const Poly *in, int axis_, double lo, double hi, Poly *out)
{
    Poly tmp;
    const Poly *src = in;
    for (int side = 0; side < 2; side++) {
        Poly *dst = side ? out : &tmp;
        double bound = side ? hi : lo, sgn = side ? -1 : 1;
        dst->n = 0;
        for (int k = 0; k < src->n; k++) {
            const double *p = src->p[k], *q = src->p[(k + 1) % src->n];
            double dp = sgn * (p[axis_] - bound), dq = sgn * (q[axis_] - bound);
            if (dp >= 0) {
                dst->p[dst->n][0] = p[0];
                dst->p[dst->n++][1] = p[1];
            }
            if ((dp >= 0) != (dq >= 0)) {
                double f = dp / (dp - dq);
                dst->p[dst->n][0] = p[0] + f * (q[0] - p[0]);
                dst->p[dst->n][1] = p[1] + f * (q[1] - p[1]);
                dst->p[dst->n++][axis_] = bound;  /* exactly on the line */
            }
        }
        src = dst;
    }
}

/* The texel value at texel-centre coordinates (x, y) of level l. */
static void value_at(const qr_Texture *t, int l, int clamp, double x, double y,
                     double out[3])
{
    qr_TexMap m = {1, {0, 0, 0}, {1, 1, 1}, clamp};
    /* bilinear() takes (u, v): x = u w - 1/2, y = (1 - v) h - 1/2. */
    bilinear(t, l, &m, (x + 0.5) / t->lw[l], 1 - (y + 0.5) / t->lh[l], out);
}

/* Adds the integral over the polygon (inside one cell) of the interpolant
   minus ref, and its area: fanned into triangles, each integrated by the
   rule of its edges' midpoints (area / 3 times the sum), which is exact
   for polynomials of degree 2, so for a bilinear one. */
static void integrate(const qr_Texture *t, int l, int clamp, const Poly *c,
                      const double ref[3], double sum[3], double *area)
{
    for (int k = 1; k + 1 < c->n; k++) {
        const double *a = c->p[0], *b = c->p[k], *d = c->p[k + 1];
        double A = 0.5 * fabs((b[0] - a[0]) * (d[1] - a[1]) - (b[1] - a[1]) * (d[0] - a[0]));
        if (A == 0) continue;
        double f[3], g[3], h[3];
        value_at(t, l, clamp, (a[0] + b[0]) / 2, (a[1] + b[1]) / 2, f);
        value_at(t, l, clamp, (b[0] + d[0]) / 2, (b[1] + d[1]) / 2, g);
        value_at(t, l, clamp, (d[0] + a[0]) / 2, (d[1] + a[1]) / 2, h);
        for (int ch = 0; ch < 3; ch++)
            sum[ch] += A * ((f[ch] - ref[ch]) + (g[ch] - ref[ch]) + (h[ch] - ref[ch])) / 3;
        *area += A;
    }
}

void qrT_mean(const qr_Texture *t, const qr_TexMap *m, const double uv[3][2],
              double out[3])
{
    /* The corners in texel-centre coordinates of level l: the coarsest
       level whose cells under the triangle's box number QRT_MEAN_CELLS at
       most is level 0 for all but triangles over millions of texels. */
    int l = 0;
    Poly tri = {3, {{0}}};
    double lo[2], hi[2];
    for (;; l++) {
        for (int k = 0; k < 3; k++) {
            tri.p[k][0] = (m->o[0] + m->s[0] * uv[k][0]) * t->lw[l] - 0.5;
            tri.p[k][1] = (1 - (m->o[1] + m->s[1] * uv[k][1])) * t->lh[l] - 0.5;
        }
        for (int a = 0; a < 2; a++) {
            lo[a] = fmin(tri.p[0][a], fmin(tri.p[1][a], tri.p[2][a]));
            hi[a] = fmax(tri.p[0][a], fmax(tri.p[1][a], tri.p[2][a]));
        }
        double cells = (floor(hi[0]) - floor(lo[0]) + 1) * (floor(hi[1]) - floor(lo[1]) + 1);
        if (cells <= QRT_MEAN_CELLS || l + 1 == t->levels) break;
    }
    /* The value at the centroid is subtracted and added back, so that a
       texture of constant value gives that value exactly. */
    double ref[3], sum[3] = {0, 0, 0}, area = 0;
    value_at(t, l, m->clamp, (tri.p[0][0] + tri.p[1][0] + tri.p[2][0]) / 3,
             (tri.p[0][1] + tri.p[1][1] + tri.p[2][1]) / 3, ref);
    /* Past every level's budget the level is the last, 1 x 1: constant. */
    double cells = (floor(hi[0]) - floor(lo[0]) + 1) * (floor(hi[1]) - floor(lo[1]) + 1);
    for (double j = floor(lo[1]); cells <= QRT_MEAN_CELLS && j <= hi[1]; j++) {
        Poly row, cell;
        clip_band(&tri, 1, j, j + 1, &row);
        if (row.n < 3) continue;
        double rlo = row.p[0][0], rhi = row.p[0][0];
        for (int k = 1; k < row.n; k++) {
            rlo = fmin(rlo, row.p[k][0]);
            rhi = fmax(rhi, row.p[k][0]);
        }
        for (double i = floor(rlo); i <= rhi; i++) {
            clip_band(&row, 0, i, i + 1, &cell);
            if (cell.n >= 3) integrate(t, l, m->clamp, &cell, ref, sum, &area);
        }
    }
    /* A triangle of no extent in uv (its corners on one point or line)
       reads the value at its centroid. */
    for (int c = 0; c < 3; c++) out[c] = area > 0 ? ref[c] + sum[c] / area : ref[c];
}

void qrT_range(const qr_Texture *t, double lo[3], double hi[3])
{
    for (int c = 0; c < 3; c++) lo[c] = INFINITY, hi[c] = -INFINITY;
    for (size_t i = 0; i < (size_t)t->width * (size_t)t->height; i++)
        for (int c = 0; c < 3; c++) {
            double x = t->level[0][3 * i + (size_t)c];
            if (!(x >= lo[c])) lo[c] = x;  /* NaN becomes the low */
            if (x > hi[c]) hi[c] = x;
        }
}

/* ---- Textures on a scene's triangles --------------------------------------- */

const qr_Texture *qrT_map(const qr_Scene *s, size_t t, const qr_TexMap *m,
                          double uv[3][2])
{
    if (!m->texture || !s->tri_uv || s->tri_uv[t][0] < 0) return NULL;
    for (int k = 0; k < 3; k++) {
        uv[k][0] = s->texcoords[s->tri_uv[t][k]][0];
        uv[k][1] = s->texcoords[s->tri_uv[t][k]][1];
    }
    return &s->textures[m->texture - 1];
}

void qrT_at(const double uv[3][2], double b1, double b2, double out[2])
{
    for (int k = 0; k < 2; k++)
        out[k] = uv[0][k] + b1 * (uv[1][k] - uv[0][k]) + b2 * (uv[2][k] - uv[0][k]);
}

void qrT_element_mean(const qr_Scene *s, size_t t, const qr_TexMap *m,
                      const double plain[3], uint32_t K, size_t local,
                      double out[3])
{
    double uv[3][2], b[3][2], sub[3][2], mean[3];
    const qr_Texture *tex = qrT_map(s, t, m, uv);
    if (!tex) {
        for (int c = 0; c < 3; c++) out[c] = plain[c];
        return;
    }
    qrE_bary(K, local, b);
    for (int k = 0; k < 3; k++) qrT_at((const double(*)[2])uv, b[k][0], b[k][1], sub[k]);
    qrT_mean(tex, m, (const double(*)[2])sub, mean);
    for (int c = 0; c < 3; c++) out[c] = plain[c] * mean[c];
}
