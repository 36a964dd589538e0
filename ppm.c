/* ppm.c - image files: binary PPM (P6, 8-bit sRGB, for looking at) and PFM
   (linear 32-bit floats, for measuring), written and read; and the whole
   PNM family read for textures (qrP_pnm_parse: P2, P3, P5, P6 of 1 to 16
   bits, Pf and PF), and TGA (qrP_tga_parse, at the end).

   PPM: "P6\n<w> <h>\n255\n", then rows top-down, 3 bytes a pixel, the
   radiance times 2^stops through the sRGB transfer curve. PFM: "PF\n<w>
   <h>\n-1.0\n" (a negative scale means little-endian), then rows bottom-up,
   3 floats a pixel, the radiance unscaled. Writing goes through qrU_Out: a
   temporary file renamed into place. The readers accept exactly what the
   formats allow (comments in PPM headers, either byte order in PFM) and
   reject short or over-long data. */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

unsigned char qrP_srgb8(double v)
{
    if (!(v > 0)) return 0;  /* also NaN */
    if (v >= 1) return 255;
    double s = v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1 / 2.4) - 0.055;
    return (unsigned char)(255 * s + 0.5);
}

static int host_little_endian(void)
{
    uint32_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 1;
}

static void put_float_le(unsigned char *dst, float f)
{
    unsigned char b[4];
    memcpy(b, &f, 4);
    for (int k = 0; k < 4; k++) dst[k] = host_little_endian() ? b[k] : b[3 - k];
}

static float get_float(const unsigned char *src, int little)
{
    unsigned char b[4];
    float f;
    for (int k = 0; k < 4; k++)
        b[k] = little == host_little_endian() ? src[k] : src[3 - k];
    memcpy(&f, b, 4);
    return f;
}

static int ends_with(const char *s, const char *suffix)
{
    size_t n = strlen(s), m = strlen(suffix);
    return n >= m && !strcmp(s + n - m, suffix);
}

void qr_image_free(qr_Image *img)
{
    if (!img) return;
    QR_FREE(img->rgb);
    QR_FREE(img);
}

int qr_image_save(const qr_Image *img, const char *path, double stops,
                  qr_Error *err)
{
    int pfm = ends_with(path, ".pfm");
    size_t w = (size_t)img->width, h = (size_t)img->height;
    size_t row = w * (pfm ? 12 : 3);
    unsigned char *buf = QR_MALLOC(row + 1);
    if (!buf) return qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    qrU_Out o;
    int rc = qrU_out_open(&o, path, err);
    if (rc) {
        QR_FREE(buf);
        return rc;
    }
    double scale = exp2(stops);
    fprintf(o.f, pfm ? "PF\n%zu %zu\n-1.0\n" : "P6\n%zu %zu\n255\n", w, h);
    for (size_t y = 0; y < h; y++) {
        /* PFM stores the bottom row first. */
        const float *src = img->rgb + 3 * w * (pfm ? h - 1 - y : y);
        for (size_t i = 0; i < 3 * w; i++) {
            if (pfm) put_float_le(buf + 4 * i, src[i]);
            else buf[i] = qrP_srgb8(src[i] * scale);
        }
        if (fwrite(buf, 1, row, o.f) != row) break;
    }
    QR_FREE(buf);
    return qrU_out_close(&o, err);
}

/* The next header token of a PNM/PFM file: digits or a word, skipping white
   space and (PNM only) # comments. Returns its end or NULL. */
static const char *token(const char *p, const char *end, int comments,
                         char *tok, size_t cap)
{
    for (;;) {
        while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r'))
            p++;
        if (comments && p < end && *p == '#') {
            while (p < end && *p != '\n') p++;
            continue;
        }
        break;
    }
    size_t n = 0;
    while (p < end && n + 1 < cap && *p != ' ' && *p != '\t' && *p != '\n' &&
           *p != '\r' && *p != '#')
        tok[n++] = *p++;
    tok[n] = 0;
    return n ? p : NULL;
}

static int parse_dim(const char *tok, long max, long *v)
{
    char *e;
    errno = 0;
    *v = strtol(tok, &e, 10);
    return !*e && !errno && *v >= 1 && *v <= max ? 0 : -1;
}

/* The samples after the header: binary (one or two bytes big-endian a
   sample, or little- or big-endian floats, bottom row first), or ASCII
   decimal numbers separated by white space. NULL or the reason. */
static const char *pnm_samples(qrP_Pnm *img, const char *p, const char *end,
                               int ascii, int little)
{
    size_t w = (size_t)img->width, h = (size_t)img->height, n = w * h * (size_t)img->channels;
    size_t size = img->is_float ? 4 : img->maxval > 255 ? 2 : 1;
    const unsigned char *px = (const unsigned char *)p;
    for (size_t k = 0; k < n; k++) {
        /* PFM stores the bottom row first; the others top-down. */
        size_t row = k / (w * (size_t)img->channels), col = k % (w * (size_t)img->channels);
        float *dst = img->v + (img->is_float ? h - 1 - row : row) * w * (size_t)img->channels + col;
        if (img->is_float) {
            *dst = get_float(px + 4 * k, little);
            continue;
        }
        unsigned long s;
        if (ascii) {
            char tok[16], *e;
            if (!(p = token(p, end, 1, tok, sizeof tok))) return "the samples end early";
            s = strtoul(tok, &e, 10);
            if (*e || tok[0] == '-') return "a sample is not a number";
        } else {
            s = size == 2 ? (unsigned long)px[2 * k] << 8 | px[2 * k + 1] : px[k];
        }
        if (s > img->maxval) return "a sample is above the maximum value";
        *dst = (float)s;
    }
    char rest[2];
    if (ascii && token(p, end, 1, rest, sizeof rest)) return "more samples than the header gives";
    return NULL;
}

int qrP_pnm_parse(const unsigned char *data, size_t len, qrP_Pnm *img,
                  const char **why)
{
    const char *p = (const char *)data, *end = p + len;
    char magic[8], ws[32], hs[32], ms[32];
    long w, h;
    memset(img, 0, sizeof *img);
    static const char *const kinds = "P2P3P5P6PfPF";
    const char *kind = (p = token(p, end, 0, magic, sizeof magic)) && strlen(magic) == 2
        ? strstr(kinds, magic) : NULL;
    if (!kind || (kind - kinds) % 2) {
        *why = "not a PNM (P2, P3, P5, P6) or PFM (Pf, PF) file";
        return QR_EINPUT;
    }
    int pfm = magic[1] == 'f' || magic[1] == 'F', ascii = magic[1] == '2' || magic[1] == '3';
    img->channels = magic[1] == '2' || magic[1] == '5' || magic[1] == 'f' ? 1 : 3;
    img->is_float = pfm;
    if (!(p = token(p, end, !pfm, ws, sizeof ws)) ||
        !(p = token(p, end, !pfm, hs, sizeof hs)) ||
        !(p = token(p, end, !pfm, ms, sizeof ms)) ||
        parse_dim(ws, QR_MAX_IMAGE, &w) || parse_dim(hs, QR_MAX_IMAGE, &h) ||
        (double)w * (double)h > QR_MAX_TEXELS) {
        *why = "bad header (size 1 .. QR_MAX_IMAGE per side, QR_MAX_TEXELS in all)";
        return QR_EINPUT;
    }
    char *e;
    qrU_Locale loc;  /* "-1.0" has a point whatever the host's locale */
    qrU_locale_begin(&loc);
    double scale = strtod(ms, &e);
    qrU_locale_end(&loc);
    if (*e || !isfinite(scale) || scale == 0 ||
        (!pfm && (scale != floor(scale) || scale < 1 || scale > 65535))) {
        *why = pfm ? "bad PFM scale" : "bad maximum value (1 .. 65535)";
        return QR_EINPUT;
    }
    if (p >= end || (*p != '\n' && *p != ' ' && *p != '\t' && *p != '\r')) {
        *why = "no white space after the header";
        return QR_EINPUT;
    }
    p++;  /* exactly one white space byte ends the header */
    img->width = (int)w;
    img->height = (int)h;
    img->maxval = pfm ? 1 : (unsigned)scale;
    /* The data must be there before the pixels are allocated: binary
       samples take their size each, ASCII ones two bytes at the least. */
    size_t n = (size_t)w * (size_t)h * (size_t)img->channels, left = (size_t)(end - p);
    size_t size = pfm ? 4 : img->maxval > 255 ? 2 : 1;
    if (ascii ? left < 2 * n - 1 : left != n * size) {
        *why = "the pixel data is not the size the header gives";
        return QR_EINPUT;
    }
    img->v = QR_MALLOC((size_t)w * (size_t)h * (size_t)img->channels * sizeof *img->v);
    if (!img->v) {
        *why = "out of memory";
        return QR_ENOMEM;
    }
    if ((*why = pnm_samples(img, p, end, ascii, scale < 0)) != NULL) {
        qrP_pnm_free(img);
        return QR_EINPUT;
    }
    return QR_OK;
}

void qrP_pnm_free(qrP_Pnm *img)
{
    QR_FREE(img->v);
    memset(img, 0, sizeof *img);
}

/* Parses an image from memory; name is for messages. */
int qr_image_parse(qr_Image **out, const char *name, const unsigned char *data,
                   size_t len, qr_Error *err)
{
    qrP_Pnm pnm;
    const char *why;
    *out = NULL;
    /* Only what qr_image_save writes: P6 of 8-bit samples, PF. */
    if (len < 2 || data[0] != 'P' || (data[1] != '6' && data[1] != 'F'))
        return qrU_error(err, QR_EINPUT, "%s: not a binary PPM (P6) or PFM (PF)",
                         name);
    int rc = qrP_pnm_parse(data, len, &pnm, &why);
    if (rc == QR_OK && pnm.maxval > 255) {
        qrP_pnm_free(&pnm);
        why = "bad maximum value (1 .. 255)";
        rc = QR_EINPUT;
    }
    if (rc != QR_OK) return qrU_error(err, rc, "%s: %s", name, why);
    qr_Image *img = qrU_calloc(1, sizeof *img);
    if (!img) {
        qrP_pnm_free(&pnm);
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", name);
    }
    img->width = pnm.width;
    img->height = pnm.height;
    img->rgb = pnm.v;  /* PPM as code / maxval */
    for (size_t k = 0; !pnm.is_float && k < 3 * (size_t)pnm.width * (size_t)pnm.height; k++)
        img->rgb[k] = (float)((double)img->rgb[k] / pnm.maxval);
    *out = img;
    return QR_OK;
}

int qr_image_load(qr_Image **out, const char *path, qr_Error *err)
{
    char *data;
    size_t len;
    *out = NULL;
    /* Binary pixels have no lines: read without qr_read_file's line limit
       (a uniform 4096 x 4096 PFM has no newline byte in 200 MB). */
    int e = qrU_read(path, 0, 0, NULL, &data, &len);
    if (e) return qrU_error(err, QR_EIO, "%s: cannot read: %s", path, strerror(e));
    int rc = qr_image_parse(out, path, (const unsigned char *)data, len, err);
    QR_FREE(data);
    return rc;
}

/* ---- TGA ------------------------------------------------------------------- */

/* Truevision TGA (the 1989 specification, version 2.0): true-colour (8-bit
   BGR or BGRA samples, 24 or 32 bits a pixel) and greyscale (8 bits),
   uncompressed (types 2, 3) or run-length encoded (10, 11), rows from the
   bottom (the default) or from the top (descriptor bit 5), and right to
   left where bit 4 says so. A TGA has no magic number: a header that is
   none of these is not taken for one. Colour-mapped and 15- or 16-bit
   images are refused with their reason. */
int qrP_tga_parse(const unsigned char *d, size_t len, qrP_Tga *img, const char **why)
{
    memset(img, 0, sizeof *img);
    if (len < 18) return (*why = "not a TGA: shorter than its header"), QR_EINPUT;
    int idlen = d[0], cmtype = d[1], type = d[2], bits = d[16], desc = d[17];
    size_t cmlen = (size_t)(d[5] | d[6] << 8), cmbits = d[7];
    int w = d[12] | d[13] << 8, h = d[14] | d[15] << 8;
    int grey = type == 3 || type == 11, rle = type >= 9;
    if (cmtype > 1 || (type != 1 && type != 2 && type != 3 && type != 9 && type != 10 && type != 11))
        return (*why = "not a TGA (its header's image type is none of TGA's)"), QR_EINPUT;
    if (type == 1 || type == 9)
        return (*why = "a colour-mapped TGA, not read"), QR_EINPUT;
    if (grey ? bits != 8 : bits != 24 && bits != 32)
        return (*why = grey ? "a greyscale TGA of other than 8 bits, not read"
                            : "a true-colour TGA of other than 24 or 32 bits (15 or 16), not read"),
               QR_EINPUT;
    if (w == 0 || h == 0) return (*why = "a TGA of no pixels"), QR_EINPUT;
    if (w > QR_MAX_IMAGE || h > QR_MAX_IMAGE || (uint64_t)w * (uint64_t)h > QR_MAX_TEXELS)
        return (*why = "the image is larger than qmcrad reads (QR_MAX_IMAGE per side, "
                       "QR_MAX_TEXELS in all)"), QR_EINPUT;
    size_t at = 18 + (size_t)idlen + (cmtype ? cmlen * ((cmbits + 7) / 8) : 0);
    if (at > len) return (*why = "a TGA cut short"), QR_EINPUT;
    int in = bits / 8, ch = grey ? 1 : 3;
    size_t n = (size_t)w * (size_t)h;
    /* What the pixels need at least, raw or in packets of up to 128 (a
       header byte and one pixel): a short file is refused before its
       image is allocated. */
    size_t least = rle ? (n + 127) / 128 * (size_t)(1 + in) : n * (size_t)in;
    if (len - at < least) return (*why = "a TGA cut short"), QR_EINPUT;
    unsigned char *px = QR_MALLOC(n * (size_t)in + 1);
    img->v = QR_MALLOC(n * (size_t)ch + 1);
    if (!px || !img->v) {
        QR_FREE(px);
        qrP_tga_free(img);
        return (*why = "out of memory"), QR_ENOMEM;
    }
    /* The pixels in file order, RLE packets expanded: a header byte, 128
       + count - 1 for one pixel repeated, count - 1 for count pixels. */
    size_t got = 0, size = n * (size_t)in;
    while (got < size) {
        size_t count = size - got, run = 0;
        if (rle) {
            if (at >= len) break;
            run = d[at] & 128;
            count = ((size_t)(d[at++] & 127) + 1) * (size_t)in;
            if (count > size - got) count = size - got;  /* a packet past the image: cut */
        }
        size_t take = run ? (size_t)in : count;
        if (len - at < take) break;
        for (size_t k = 0; k < count; k++) px[got + k] = d[at + (run ? k % (size_t)in : k)];
        at += take;
        got += count;
    }
    if (got < size) {
        QR_FREE(px);
        qrP_tga_free(img);
        return (*why = "a TGA cut short"), QR_EINPUT;
    }
    /* Rows top-down, left to right, BGR as RGB; alpha dropped. */
    int top = desc & 32, right = desc & 16;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            size_t fy = top ? (size_t)y : (size_t)(h - 1 - y), fx = right ? (size_t)(w - 1 - x) : (size_t)x;
            const unsigned char *s = px + (fy * (size_t)w + fx) * (size_t)in;
            unsigned char *o = img->v + ((size_t)y * (size_t)w + (size_t)x) * (size_t)ch;
            if (grey) o[0] = s[0];
            else o[0] = s[2], o[1] = s[1], o[2] = s[0];
        }
    QR_FREE(px);
    img->width = w;
    img->height = h;
    img->channels = ch;
    return QR_OK;
}

void qrP_tga_free(qrP_Tga *img)
{
    QR_FREE(img->v);
    memset(img, 0, sizeof *img);
}
