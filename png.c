/* png.c - PNG images (ISO/IEC 15948, the W3C PNG specification) decoded
   to their samples, for textures: every colour type (grey, grey + alpha,
   RGB, RGBA, palette), every bit depth (1, 2, 4, 8, 16), non-interlaced
   and Adam7.

   The file is a signature and a sequence of chunks, each a length, a
   four-letter type, the data and a CRC-32 of type and data (checked). IHDR
   gives the size and the format; PLTE the palette; the IDAT chunks, joined,
   are one zlib stream (inflate.c) of filtered scanlines: each row a filter
   byte (0 none, 1 sub, 2 up, 3 average, 4 Paeth) and the row's bytes as
   differences. Adam7 stores seven smaller images (passes) one after
   another, each filtered on its own.

   Bounds: the size is checked against QR_MAX_TEXELS before anything is
   allocated, the stream is inflated into exactly the bytes its scanlines
   need (a longer one, a zip bomb, is refused at that bound), and every
   chunk's length is checked against the bytes left. Ancillary chunks
   (tRNS, gAMA, iCCP, text...) are skipped: a texture is a reflectance,
   its alpha and colour profile are not used. */
#include <string.h>

#include "qr_internal.h"

static const unsigned char signature[8] = {137, 'P', 'N', 'G', 13, 10, 26, 10};

static uint32_t be32(const unsigned char *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}

/* Samples per pixel of each colour type (0 grey, 2 RGB, 3 palette index,
   4 grey + alpha, 6 RGBA), 0 for the others. */
static int samples_of(int type)
{
    switch (type) {
    case 0: case 3: return 1;
    case 4: return 2;
    case 2: return 3;
    case 6: return 4;
    default: return 0;
    }
}

/* Whether the bit depth is one the colour type allows. */
static int depth_ok(int type, int depth)
{
    switch (type) {
    case 0: return depth == 1 || depth == 2 || depth == 4 || depth == 8 || depth == 16;
    case 3: return depth == 1 || depth == 2 || depth == 4 || depth == 8;
    case 2: case 4: case 6: return depth == 8 || depth == 16;
    default: return 0;
    }
}

/* The Adam7 passes: start and step in x and y; pass 0 alone for a
   non-interlaced image. */
static const int adam7[7][4] = {
    {0, 8, 0, 8}, {4, 8, 0, 8}, {0, 4, 4, 8}, {2, 4, 0, 4},
    {0, 2, 2, 4}, {1, 2, 0, 2}, {0, 1, 1, 2}};
static const int plain[1][4] = {{0, 1, 0, 1}};

/* The pixels of a pass across an extent: ceil((n - start) / step). */
static size_t pass_extent(uint32_t n, int start, int step)
{
    return n > (uint32_t)start ? (n - (uint32_t)start + (uint32_t)step - 1) / (uint32_t)step : 0;
}

static size_t row_bytes(size_t width, int bits_per_pixel)
{
    return (width * (size_t)bits_per_pixel + 7) / 8;
}

static int paeth(int a, int b, int c)
{
    int p = a + b - c, pa = p > a ? p - a : a - p, pb = p > b ? p - b : b - p,
        pc = p > c ? p - c : c - p;
    return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
}

/* Undoes the filter of one scanline in place; prev is the row above
   (zeros for the first), bpp the bytes per whole pixel (at least 1). */
static int unfilter(unsigned char *row, const unsigned char *prev, size_t n,
                    int filter, size_t bpp)
{
    for (size_t k = 0; k < n; k++) {
        int a = k >= bpp ? row[k - bpp] : 0, b = prev[k],
            c = k >= bpp ? prev[k - bpp] : 0, x;
        switch (filter) {
        case 0: x = 0; break;
        case 1: x = a; break;
        case 2: x = b; break;
        case 3: x = (a + b) / 2; break;
        case 4: x = paeth(a, b, c); break;
        default: return -1;
        }
        row[k] = (unsigned char)(row[k] + x);
    }
    return 0;
}

/* Sample s of pixel x in an unfiltered row: a depth-bit field, most
   significant first. */
static unsigned sample_at(const unsigned char *row, size_t x, int s, int spp,
                          int depth)
{
    size_t i = x * (size_t)spp + (size_t)s;
    if (depth == 16) return (unsigned)row[2 * i] << 8 | row[2 * i + 1];
    if (depth == 8) return row[i];
    size_t bit = i * (size_t)depth;
    return (unsigned)(row[bit / 8] >> (8 - depth - bit % 8)) & ((1u << depth) - 1);
}

typedef struct Header {
    uint32_t width, height;
    int depth, type, interlace, spp;
    unsigned char palette[256][3];
    int npalette;
} Header;

/* Unfilters the passes in raw (exactly their bytes) and writes every pixel
   into img: samples as stored, palette indices looked up. */
static const char *scatter(const Header *h, unsigned char *raw, qrN_Png *img)
{
    const int (*pass)[4] = h->interlace ? adam7 : plain;
    int npass = h->interlace ? 7 : 1, bpp_bits = h->spp * h->depth;
    size_t bpp = (size_t)(bpp_bits + 7) / 8, pos = 0;
    static const unsigned char zeros[8 * QR_MAX_IMAGE];
    for (int p = 0; p < npass; p++) {
        size_t pw = pass_extent(h->width, pass[p][0], pass[p][1]),
               ph = pass_extent(h->height, pass[p][2], pass[p][3]);
        if (pw == 0 || ph == 0) continue;  /* an empty pass has no bytes */
        size_t n = row_bytes(pw, bpp_bits);
        const unsigned char *prev = zeros;
        for (size_t y = 0; y < ph; y++, pos += 1 + n) {
            unsigned char *row = raw + pos + 1;
            if (unfilter(row, prev, n, raw[pos], bpp))
                return "a scanline has an unknown filter type";
            prev = row;
            size_t iy = (size_t)pass[p][2] + y * (size_t)pass[p][3];
            for (size_t x = 0; x < pw; x++) {
                size_t ix = (size_t)pass[p][0] + x * (size_t)pass[p][1];
                uint16_t *dst = img->v + (iy * h->width + ix) * (size_t)img->channels;
                if (h->type == 3) {
                    unsigned k = sample_at(row, x, 0, 1, h->depth);
                    if ((int)k >= h->npalette) return "a palette index past the palette";
                    for (int c = 0; c < 3; c++) dst[c] = h->palette[k][c];
                } else {
                    for (int s = 0; s < h->spp; s++)
                        dst[s] = (uint16_t)sample_at(row, x, s, h->spp, h->depth);
                }
            }
        }
    }
    return NULL;
}

/* The bytes the scanlines of all passes take, filter bytes included. */
static size_t raw_size(const Header *h)
{
    const int (*pass)[4] = h->interlace ? adam7 : plain;
    size_t total = 0;
    for (int p = 0; p < (h->interlace ? 7 : 1); p++) {
        size_t pw = pass_extent(h->width, pass[p][0], pass[p][1]),
               ph = pass_extent(h->height, pass[p][2], pass[p][3]);
        if (pw && ph) total += ph * (1 + row_bytes(pw, h->spp * h->depth));
    }
    return total;
}

static const char *read_ihdr(Header *h, const unsigned char *d, uint32_t len)
{
    if (len != 13) return "IHDR is not 13 bytes";
    h->width = be32(d);
    h->height = be32(d + 4);
    h->depth = d[8];
    h->type = d[9];
    h->interlace = d[12];
    h->spp = samples_of(h->type);
    if (h->width == 0 || h->height == 0) return "the image is empty (IHDR)";
    if (h->width > QR_MAX_IMAGE || h->height > QR_MAX_IMAGE ||
        (uint64_t)h->width * h->height > QR_MAX_TEXELS)
        return "the image is larger than qmcrad reads (QR_MAX_IMAGE per side, "
               "QR_MAX_TEXELS in all)";
    if (!h->spp || !depth_ok(h->type, h->depth))
        return "IHDR names a colour type and bit depth PNG does not have";
    if (d[10] != 0 || d[11] != 0 || h->interlace > 1)
        return "IHDR names an unknown compression, filter or interlace method";
    return NULL;
}

/* Walks the chunks: the header, the palette, the IDAT data joined in *idat
   (QR_MALLOC'd). NULL, or the reason the file is refused. */
static const char *read_chunks(Header *h, const unsigned char *data, size_t len,
                               unsigned char **idat, size_t *nidat, int *oom)
{
    size_t pos = 8, cap = 0;
    int seen_ihdr = 0, idat_done = 0;
    for (;;) {
        if (len - pos < 12) return "the file ends before IEND";
        uint32_t n = be32(data + pos);
        const unsigned char *type = data + pos + 4, *d = data + pos + 8;
        if (n > 0x7fffffffu || n > len - pos - 12)
            return "a chunk's length runs past the end of the file";
        if (qrZ_crc32(0, type, (size_t)n + 4) != be32(d + n))
            return "a chunk's CRC-32 does not match";
        pos += 12 + (size_t)n;
        if (!seen_ihdr && memcmp(type, "IHDR", 4)) return "the first chunk is not IHDR";
        if (!memcmp(type, "IHDR", 4)) {
            if (seen_ihdr) return "a second IHDR";
            const char *why = read_ihdr(h, d, n);
            if (why) return why;
            seen_ihdr = 1;
        } else if (!memcmp(type, "PLTE", 4)) {
            if (n % 3 || n == 0 || n / 3 > 256) return "PLTE is not 1 to 256 RGB entries";
            h->npalette = (int)(n / 3);
            memcpy(h->palette, d, n);
        } else if (!memcmp(type, "IDAT", 4)) {
            if (idat_done) return "IDAT chunks are not consecutive";
            if (*nidat + n > cap) {
                size_t want = cap ? cap : 4096;
                while (want < *nidat + n) want *= 2;
                unsigned char *b = QR_REALLOC(*idat, want);
                if (!b) { *oom = 1; return "out of memory"; }
                *idat = b;
                cap = want;
            }
            if (n) memcpy(*idat + *nidat, d, n);
            *nidat += n;
        } else if (!memcmp(type, "IEND", 4)) {
            return *nidat ? NULL : "no IDAT chunk";
        } else if (!(type[0] & 0x20)) {
            return "an unknown critical chunk (its type's first letter is upper case)";
        }
        if (*nidat && memcmp(type, "IDAT", 4)) idat_done = 1;
    }
}

void qrN_free(qrN_Png *img)
{
    QR_FREE(img->v);
    memset(img, 0, sizeof *img);
}

int qrN_decode(const unsigned char *data, size_t len, qrN_Png *img,
               const char **why)
{
    Header h;
    unsigned char *idat = NULL, *raw = NULL;
    size_t nidat = 0, nraw = 0;
    int oom = 0;
    memset(&h, 0, sizeof h);
    memset(img, 0, sizeof *img);
    *why = NULL;
    if (len < 8 || memcmp(data, signature, 8)) {
        *why = "not a PNG file (no PNG signature)";
        return QR_EINPUT;
    }
    *why = read_chunks(&h, data, len, &idat, &nidat, &oom);
    if (!*why && h.type == 3 && !h.npalette) *why = "a palette image without PLTE";
    if (*why) {
        QR_FREE(idat);
        return oom ? QR_ENOMEM : QR_EINPUT;
    }
    /* Exactly the scanlines' bytes: no more may come out of the stream. */
    size_t need = raw_size(&h);
    int rc = qrZ_zlib(idat, nidat, need, &raw, &nraw, why);
    QR_FREE(idat);
    if (rc == QR_OK && nraw != need) {
        *why = "the image data is shorter than its scanlines";
        rc = QR_EINPUT;
    }
    if (rc == QR_OK) {
        img->width = (int)h.width;
        img->height = (int)h.height;
        img->channels = h.type == 3 ? 3 : h.spp;
        img->maxval = h.type == 3 ? 255 : (1u << h.depth) - 1;
        img->v = qrU_calloc((size_t)h.width * h.height * (size_t)img->channels,
                            sizeof *img->v);
        if (!img->v) {
            *why = "out of memory";
            rc = QR_ENOMEM;
        } else if ((*why = scatter(&h, raw, img)) != NULL) {
            rc = QR_EINPUT;
        }
    }
    QR_FREE(raw);
    if (rc != QR_OK) qrN_free(img);
    return rc;
}
