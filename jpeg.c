/* jpeg.c - JPEG images (ITU-T T.81) as textures: baseline and extended
   sequential and progressive Huffman-coded 8-bit data, greyscale or
   YCbCr (or RGB, as an Adobe marker or the components' names say).

   Every scan's coefficients are kept, for every block of every component,
   and the blocks are transformed once the last scan is read: one path for
   sequential and progressive files. The inverse DCT is the accurate
   integer one of the Independent JPEG Group's libjpeg (jidctint.c: the
   Loeffler-Ligtenberg-Moschytz factorization in 13-bit fixed point, two
   passes), the chroma is upsampled as libjpeg does by default (a
   triangular filter, 3/4 and 1/4, where a component has half the samples
   of the image across or across and down; each sample repeated for other
   integer ratios, 4:1:1 among them) and YCbCr becomes RGB with libjpeg's
   16-bit fixed-point tables. So a decoded sample is the one libjpeg's
   djpeg writes with its defaults (tests/jpeg checks them all).

   Refused, each with its reason: arithmetic coding, lossless and
   hierarchical modes, 12-bit samples, four components (CMYK, YCCK), a
   DNL marker, sampling factors without an integer ratio; and hostile data:
   sizes past QR_MAX_IMAGE or QR_MAX_TEXELS or past what the file's bytes
   can code (an eighth of a byte a block at least), a Huffman table that
   over-fills its code space, a code that no table has, a scan cut short
   or past its end, progressive scans out of order, marker segments of a
   wrong length. */
#include <stdint.h>
#include <string.h>

#include "qr_internal.h"

/* The zig-zag order: the k-th coefficient sent is block[zigzag[k]]; 15
   more entries so that a run past 63 lands in a harmless place. */
static const unsigned char zigzag[64 + 16] = {
    0,  1,  8,  16, 9,  2,  3,  10, 17, 24, 32, 25, 18, 11, 4,  5,
    12, 19, 26, 33, 40, 48, 41, 34, 27, 20, 13, 6,  7,  14, 21, 28,
    35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51,
    58, 59, 52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63,
    63, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63, 63};

#define FAST 9  /* Huffman codes of up to this many bits looked up at once */

/* A Huffman table (T.81 C and F.2.2.3): codes of each length are
   consecutive, so a code of length l is found by maxcode[l]; the short
   ones by a table of FAST bits (symbol << 4 | length, 0: not there). */
typedef struct Huff {
    unsigned char symbol[256];
    int32_t maxcode[17];     /* the largest code of each length, -1: none */
    int32_t delta[17];       /* symbol index = code + delta[l] */
    uint16_t fast[1 << FAST];
    int defined;
} Huff;

typedef struct Component {
    int id, h, v, tq;        /* its name, sampling factors, quantization table */
    int bw, bh;              /* blocks across and down, the MCUs' padding */
    int w, h_px;             /* its samples across and down (T.81 A.1.1) */
    int16_t *coef;           /* bw x bh blocks of 64, natural order */
    int dc_table, ac_table;  /* of the current scan */
    int pred;                /* the DC predictor */
    int first_dc;            /* 1 once a first DC scan has been read */
    signed char al[64];      /* progressive: each coefficient's last Al, -1 none */
    unsigned char *px;       /* w x h_px samples after the inverse DCT */
} Component;

typedef struct Jpeg {
    const unsigned char *p, *end;
    size_t len;              /* the whole file's */
    const char *why;
    int width, height, ncomp, progressive, hmax, vmax, mcux, mcuy;
    Component comp[3];
    uint16_t quant[4][64];   /* natural order */
    int quant_defined[4];
    Huff dc[4], ac[4];
    int restart;             /* the restart interval in MCUs, 0: none */
    int adobe, transform, jfif;
    /* The entropy-coded data of a scan: bits taken from the highest. */
    uint32_t buf;
    int nbits;               /* bits in buf, of which the last phantom are */
    int phantom;             /* zeros put past the end of the data */
    int at_marker;           /* the reader stopped at a marker */
    unsigned eobrun;         /* progressive: blocks left of an end-of-band run */
} Jpeg;

static int fail(Jpeg *j, const char *why)
{
    if (!j->why) j->why = why;
    return -1;
}

/* ---- Bits of a scan ---------------------------------------------------- */

/* buf holds 25 bits or more: the next bytes of the scan with the stuffed
   0x00 after each 0xFF removed, or once a marker (0xFF and not 0) or the
   end is met, zeros, counted as phantom. */
static void fill(Jpeg *j)
{
    while (j->nbits <= 24) {
        unsigned byte = 0;
        if (!j->at_marker && j->p < j->end) {
            byte = *j->p;
            if (byte == 0xFF) {
                unsigned next = j->p + 1 < j->end ? j->p[1] : 0xD9;
                if (next == 0) {
                    j->p += 2;
                } else {
                    j->at_marker = 1;  /* left for the parser (or a restart) */
                    byte = 0;
                    j->phantom += 8;
                }
            } else {
                j->p++;
            }
        } else {
            j->phantom += 8;
        }
        j->buf |= (uint32_t)byte << (24 - j->nbits);
        j->nbits += 8;
    }
}

/* n bits used up: 0, or -1 if they reach past the data. */
static int consume(Jpeg *j, int n)
{
    j->buf <<= n;
    j->nbits -= n;
    return j->nbits < j->phantom ? fail(j, "a scan ends before its data (the file is cut "
                                           "short, or a marker is inside the data)") : 0;
}

/* Takes n (0 .. 16) bits; past the data, an error. */
static unsigned take(Jpeg *j, int n)
{
    if (n == 0) return 0;
    fill(j);
    unsigned v = j->buf >> (32 - n);
    consume(j, n);
    return v;
}

/* The value of an n-bit magnitude category (T.81 F.2.2.1, EXTEND). */
static int extend(unsigned v, int n)
{
    return n == 0 ? 0 : v < (1u << (n - 1)) ? (int)v - (1 << n) + 1 : (int)v;
}

/* The next symbol of code h: its short codes by the table, the longer by
   maxcode; -1 and the reason where the data has no code of h. */
static int decode(Jpeg *j, const Huff *h)
{
    fill(j);
    unsigned e = h->fast[j->buf >> (32 - FAST)];
    if (e) return consume(j, e & 15) ? -1 : (int)(e >> 4);
    for (int len = FAST + 1; len <= 16; len++) {
        int32_t code = (int32_t)(j->buf >> (32 - len));
        if (code <= h->maxcode[len])
            return consume(j, len) ? -1 : h->symbol[code + h->delta[len]];
    }
    return fail(j, "a Huffman code that its table does not have");
}

/* ---- Marker segments ---------------------------------------------------- */

static unsigned be16(const unsigned char *p)
{
    return (unsigned)p[0] << 8 | p[1];
}

/* DHT: tables of 16 counts and their symbols (T.81 B.2.4.2). The codes
   assigned in order must fit their lengths: a table that asks for more
   codes of a length than are left is refused. */
static int read_dht(Jpeg *j, const unsigned char *s, size_t n)
{
    while (n > 0) {
        if (n < 17) return fail(j, "a Huffman table (DHT) cut short");
        int tc = s[0] >> 4, th = s[0] & 15;
        if (tc > 1 || th > 3) return fail(j, "a Huffman table (DHT) of a class or slot past 1, 3");
        size_t total = 0;
        for (int l = 1; l <= 16; l++) total += s[l];
        if (total > 256 || n < 17 + total) return fail(j, "a Huffman table (DHT) with more "
                                                        "symbols than it holds");
        Huff *h = tc ? &j->ac[th] : &j->dc[th];
        memset(h, 0, sizeof *h);
        memcpy(h->symbol, s + 17, total);
        int32_t code = 0;
        int k = 0;
        for (int l = 1; l <= 16; l++) {
            int count = s[l];
            h->delta[l] = k - code;
            code += count;
            k += count;
            if (code > (1 << l)) return fail(j, "a Huffman table (DHT) whose codes overflow "
                                                "their lengths");
            h->maxcode[l] = count ? code - 1 : -1;
            code <<= 1;
        }
        /* The short codes into the lookup table. */
        code = 0;
        k = 0;
        for (int l = 1; l <= FAST; l++, code <<= 1)
            for (int c = 0; c < s[l]; c++, code++, k++)
                for (int fill = 0; fill < 1 << (FAST - l); fill++)
                    h->fast[code << (FAST - l) | fill] = (uint16_t)(h->symbol[k] << 4 | l);
        h->defined = 1;
        s += 17 + total;
        n -= 17 + total;
    }
    return 0;
}

/* DQT: 8- or 16-bit tables in zig-zag order (B.2.4.1). */
static int read_dqt(Jpeg *j, const unsigned char *s, size_t n)
{
    while (n > 0) {
        int pq = s[0] >> 4, tq = s[0] & 15;
        size_t size = 1 + 64 * (size_t)(pq + 1);
        if (pq > 1 || tq > 3) return fail(j, "a quantization table (DQT) of a precision or slot "
                                            "past 1, 3");
        if (n < size) return fail(j, "a quantization table (DQT) cut short");
        for (int k = 0; k < 64; k++)
            j->quant[tq][zigzag[k]] = (uint16_t)(pq ? be16(s + 1 + 2 * k) : s[1 + k]);
        j->quant_defined[tq] = 1;
        s += size;
        n -= size;
    }
    return 0;
}

/* SOF: the frame (B.2.2), its component grids and coefficient arrays. */
static int read_sof(Jpeg *j, const unsigned char *s, size_t n)
{
    if (j->width) return fail(j, "a second frame header (SOF)");
    if (n < 6) return fail(j, "a frame header (SOF) cut short");
    if (s[0] != 8) return fail(j, "a JPEG of 12-bit (or other than 8-bit) samples");
    j->height = (int)be16(s + 1);
    j->width = (int)be16(s + 3);
    j->ncomp = s[5];
    if (j->height == 0) return fail(j, "a JPEG whose height is given later (DNL), not read");
    if (j->width == 0) return fail(j, "a JPEG of width 0");
    if (j->width > QR_MAX_IMAGE || j->height > QR_MAX_IMAGE ||
        (uint64_t)j->width * (uint64_t)j->height > QR_MAX_TEXELS)
        return fail(j, "the image is larger than qmcrad reads (QR_MAX_IMAGE per side, "
                       "QR_MAX_TEXELS in all)");
    if (j->ncomp == 4) return fail(j, "a JPEG of four components (CMYK or YCCK), not read");
    if (j->ncomp != 1 && j->ncomp != 3) return fail(j, "a JPEG of other than 1 or 3 components");
    if (n != 6 + 3 * (size_t)j->ncomp) return fail(j, "a frame header (SOF) of a wrong length");
    j->hmax = j->vmax = 1;
    for (int c = 0; c < j->ncomp; c++) {
        Component *k = &j->comp[c];
        k->id = s[6 + 3 * c];
        k->h = s[7 + 3 * c] >> 4;
        k->v = s[7 + 3 * c] & 15;
        k->tq = s[8 + 3 * c];
        if (k->h < 1 || k->h > 4 || k->v < 1 || k->v > 4 || k->tq > 3)
            return fail(j, "a component's sampling factors or table past 1 .. 4, 3");
        for (int d = 0; d < c; d++)
            if (j->comp[d].id == k->id) return fail(j, "two components of one name");
        j->hmax = k->h > j->hmax ? k->h : j->hmax;
        j->vmax = k->v > j->vmax ? k->v : j->vmax;
    }
    j->mcux = (j->width + 8 * j->hmax - 1) / (8 * j->hmax);
    j->mcuy = (j->height + 8 * j->vmax - 1) / (8 * j->vmax);
    uint64_t blocks = 0;
    for (int c = 0; c < j->ncomp; c++) {
        Component *k = &j->comp[c];
        if (j->hmax % k->h || j->vmax % k->v)
            return fail(j, "sampling factors without an integer ratio, not upsampled");
        k->w = (j->width * k->h + j->hmax - 1) / j->hmax;
        k->h_px = (j->height * k->v + j->vmax - 1) / j->vmax;
        blocks += (uint64_t)((k->w + 7) / 8) * (uint64_t)((k->h_px + 7) / 8);
    }
    /* Every block's DC is coded in some scan, in one bit at least: a file
       shorter than an eighth of its blocks cannot hold its image, and is
       refused before its coefficients are allocated (a few bytes cannot
       ask for hundreds of megabytes). */
    if (blocks > 8 * (uint64_t)j->len)
        return fail(j, "a JPEG too short for its size (every 8 x 8 block needs a bit at least)");
    for (int c = 0; c < j->ncomp; c++) {
        Component *k = &j->comp[c];
        k->bw = j->mcux * k->h;
        k->bh = j->mcuy * k->v;
        k->coef = qrU_calloc((size_t)k->bw * (size_t)k->bh, 64 * sizeof *k->coef);
        if (!k->coef) return fail(j, "out of memory");
        memset(k->al, -1, sizeof k->al);
    }
    return 0;
}

/* APP0 JFIF and APP14 Adobe: what says the components are RGB. */
static void read_app(Jpeg *j, int marker, const unsigned char *s, size_t n)
{
    if (marker == 0xE0 && n >= 5 && !memcmp(s, "JFIF\0", 5)) j->jfif = 1;
    if (marker == 0xEE && n >= 12 && !memcmp(s, "Adobe", 5)) {
        j->adobe = 1;
        j->transform = s[11];
    }
}

/* ---- Scans -------------------------------------------------------------- */

/* One block's part of a scan (T.81 F.2.2 and G.1.2), into coef. */
static int block(Jpeg *j, Component *k, int16_t *coef, int ss, int se, int ah, int al)
{
    if (!j->progressive) {  /* sequential: DC and all 63 AC */
        int s = decode(j, &j->dc[k->dc_table]);
        if (s < 0 || s > 11) return fail(j, "a DC difference past 11 bits");
        k->pred = (int16_t)(k->pred + extend(take(j, s), s));  /* hostile runs wrap */
        coef[0] = (int16_t)k->pred;
        for (int i = 1; i < 64 && !j->why;) {
            int rs = decode(j, &j->ac[k->ac_table]);
            if (rs < 0) return -1;
            int r = rs >> 4, size = rs & 15;
            if (size == 0) {
                if (r != 15) break;  /* end of block */
                i += 16;
                continue;
            }
            i += r;
            if (i > 63) return fail(j, "a coefficient past the 64th of its block");
            coef[zigzag[i++]] = (int16_t)extend(take(j, size), size);
        }
        return j->why ? -1 : 0;
    }
    if (ss == 0) {  /* DC, first or refined (G.1.2.1) */
        if (ah == 0) {
            int s = decode(j, &j->dc[k->dc_table]);
            if (s < 0 || s > 11) return fail(j, "a DC difference past 11 bits");
            k->pred = (int16_t)(k->pred + extend(take(j, s), s));  /* hostile runs wrap */
            coef[0] = (int16_t)(k->pred * (1 << al));
        } else if (take(j, 1)) {
            coef[0] = (int16_t)(coef[0] | 1 << al);
        }
        return j->why ? -1 : 0;
    }
    const Huff *h = &j->ac[k->ac_table];
    if (ah == 0) {  /* AC, first (G.1.2.2) */
        if (j->eobrun) {
            j->eobrun--;
            return 0;
        }
        for (int i = ss; i <= se && !j->why;) {
            int rs = decode(j, h);
            if (rs < 0) return -1;
            int r = rs >> 4, size = rs & 15;
            if (size == 0) {
                if (r < 15) {  /* an end-of-band run of 2^r + bits blocks, this one first */
                    j->eobrun = (1u << r) + take(j, r) - 1;
                    break;
                }
                i += 16;
                continue;
            }
            i += r;
            if (i > se) return fail(j, "a coefficient past the end of its band");
            coef[zigzag[i++]] = (int16_t)(extend(take(j, size), size) * (1 << al));
        }
        return j->why ? -1 : 0;
    }
    /* AC, refined (G.1.2.3): one more bit of every coefficient already
       non-zero, and new coefficients of magnitude 1 << al among the zeros. */
    int one = 1 << al, i = ss;
    if (!j->eobrun) {
        while (i <= se && !j->why) {
            int rs = decode(j, h);
            if (rs < 0) return -1;
            int r = rs >> 4, size = rs & 15, value = 0;
            if (size == 0 && r < 15) {
                j->eobrun = (1u << r) + take(j, r);
                break;  /* the rest of the band is refined below */
            }
            if (size == 1) value = take(j, 1) ? one : -one;
            else if (size != 0) return fail(j, "a refined coefficient larger than one step");
            /* Past r zeros (refining the non-zero ones on the way), then
               the new one (size 0, r 15: sixteen zeros). */
            for (; i <= se; i++) {
                int16_t *c = &coef[zigzag[i]];
                if (*c != 0) {
                    if (take(j, 1) && !(*c & one)) *c = (int16_t)(*c + (*c > 0 ? one : -one));
                } else if (r-- == 0) {
                    if (value) *c = (int16_t)value;
                    i++;
                    break;
                }
            }
        }
        if (j->why) return -1;
        if (!j->eobrun) return 0;
    }
    /* In an end-of-band run: the non-zero coefficients refined. */
    for (; i <= se; i++) {
        int16_t *c = &coef[zigzag[i]];
        if (*c != 0 && take(j, 1) && !(*c & one)) *c = (int16_t)(*c + (*c > 0 ? one : -one));
    }
    j->eobrun--;
    return j->why ? -1 : 0;
}

/* After each restart interval: the bits dropped, the RSTn marker expected
   (m counts them, mod 8), the predictors and the run reset. */
static int restart(Jpeg *j, int m, Component **sc, int ns)
{
    j->buf = 0;
    j->nbits = j->phantom = 0;
    while (j->p + 1 < j->end && j->p[0] == 0xFF && j->p[1] == 0xFF) j->p++;  /* fill bytes */
    if (j->p + 1 >= j->end || j->p[0] != 0xFF || j->p[1] != 0xD0 + (m & 7))
        return fail(j, "a restart marker (RSTn) missing or out of order");
    j->p += 2;
    j->at_marker = 0;
    for (int c = 0; c < ns; c++) sc[c]->pred = 0;
    j->eobrun = 0;
    return 0;
}

/* SOS and the scan's data (B.2.3): its components, band and bit
   positions checked against the frame and, in a progressive file,
   against the scans before (G.1.1.1.1); then every MCU. */
static int read_scan(Jpeg *j, const unsigned char *s, size_t n)
{
    if (!j->width) return fail(j, "a scan (SOS) before the frame header (SOF)");
    if (n < 1) return fail(j, "a scan header (SOS) cut short");
    int ns = s[0];
    if (ns < 1 || ns > j->ncomp || n != 4 + 2 * (size_t)ns)
        return fail(j, "a scan header (SOS) of a wrong length or component count");
    Component *sc[3];
    int blocks = 0;
    for (int c = 0; c < ns; c++) {
        int id = s[1 + 2 * c], d = 0;
        while (d < j->ncomp && j->comp[d].id != id) d++;
        if (d == j->ncomp) return fail(j, "a scan of a component the frame does not have");
        sc[c] = &j->comp[d];
        for (int e = 0; e < c; e++)
            if (sc[e] == sc[c]) return fail(j, "a scan names one component twice");
        sc[c]->dc_table = s[2 + 2 * c] >> 4;
        sc[c]->ac_table = s[2 + 2 * c] & 15;
        if (sc[c]->dc_table > 3 || sc[c]->ac_table > 3)
            return fail(j, "a scan's Huffman table slot past 3");
        blocks += sc[c]->h * sc[c]->v;
    }
    int ss = s[1 + 2 * ns], se = s[2 + 2 * ns], ah = s[3 + 2 * ns] >> 4, al = s[3 + 2 * ns] & 15;
    if (ns > 1 && blocks > 10) return fail(j, "a scan of more than 10 blocks an MCU");
    if (!j->progressive && (ss != 0 || se != 63 || ah != 0 || al != 0))
        return fail(j, "a sequential scan of a band other than 0 .. 63");
    if (j->progressive) {
        if (ss > se || se > 63 || (ss == 0 && se != 0) || (ss > 0 && ns != 1) || al > 13 ||
            (ah != 0 && ah != al + 1))
            return fail(j, "a progressive scan whose band or bit positions are invalid");
        for (int c = 0; c < ns; c++) {
            if (ss > 0 && !sc[c]->first_dc)
                return fail(j, "a progressive scan out of order: AC before the first DC scan");
            for (int k = ss; k <= se; k++) {
                int last = sc[c]->al[k];
                if ((ah == 0 && last != -1) || (ah != 0 && last != ah))
                    return fail(j, "a progressive scan out of order: a coefficient's bits "
                                   "refined before they were sent, or sent twice");
                sc[c]->al[k] = (signed char)al;
            }
            if (ss == 0 && ah == 0) sc[c]->first_dc = 1;
        }
    }
    for (int c = 0; c < ns; c++) {
        if ((ss == 0 && ah == 0 && !j->dc[sc[c]->dc_table].defined) ||
            ((se > 0) && !j->ac[sc[c]->ac_table].defined))
            return fail(j, "a scan uses a Huffman table never defined");
        sc[c]->pred = 0;
    }
    j->p = s + n;
    j->buf = 0;
    j->nbits = j->phantom = j->at_marker = 0;
    j->eobrun = 0;
    /* One component alone: its blocks in raster order over its own
       samples; several: MCU by MCU, each component's h x v blocks. */
    int across = ns == 1 ? (sc[0]->w + 7) / 8 : j->mcux;
    int down = ns == 1 ? (sc[0]->h_px + 7) / 8 : j->mcuy;
    long mcu = 0, rst = 0;
    for (int my = 0; my < down; my++)
        for (int mx = 0; mx < across; mx++, mcu++) {
            if (j->restart && mcu > 0 && mcu % j->restart == 0 && restart(j, (int)rst++, sc, ns))
                return -1;
            for (int c = 0; c < ns; c++) {
                Component *k = sc[c];
                int bh = ns == 1 ? 1 : k->v, bwid = ns == 1 ? 1 : k->h;
                for (int y = 0; y < bh; y++)
                    for (int x = 0; x < bwid; x++) {
                        size_t bx = (size_t)(mx * bwid + x), by = (size_t)(my * bh + y);
                        if (block(j, k, k->coef + 64 * (by * (size_t)k->bw + bx), ss, se, ah, al))
                            return -1;
                    }
            }
        }
    /* Past the scan's padding, to the next marker. */
    while (j->p + 1 < j->end && !(j->p[0] == 0xFF && j->p[1] != 0 && j->p[1] != 0xFF)) j->p++;
    return 0;
}

/* ---- Samples -------------------------------------------------------------- */

/* libjpeg's accurate integer IDCT (jidctint.c), coefficients times their
   quantization step in: 13 fractional bits of the constants, 2 more bits
   kept between the passes, each output rounded once. */
#define CONST_BITS 13
#define PASS1_BITS 2
#define F(x) ((int64_t)((x) * (1 << CONST_BITS) + 0.5))
#define DESCALE(x, n) (((x) + ((int64_t)1 << ((n) - 1))) >> (n))

/* One 1-D inverse DCT of in[0], in[s], .. in[7 s] into out[] (8 values,
   shift bits descaled), the even and odd parts of the LL&M flow graph. In
   64 bits: valid data stays within 32 (libjpeg's own range), and hostile
   coefficients (32767 times a step of 65535) cannot overflow. */
static void idct8(const int64_t *in, int s, int64_t *out, int shift)
{
    int64_t z2 = in[2 * s], z3 = in[6 * s];
    int64_t z1 = (z2 + z3) * F(0.541196100);
    int64_t tmp2 = z1 + z3 * -F(1.847759065), tmp3 = z1 + z2 * F(0.765366865);
    int64_t tmp0 = (in[0] + in[4 * s]) * (1 << CONST_BITS);
    int64_t tmp1 = (in[0] - in[4 * s]) * (1 << CONST_BITS);
    int64_t t10 = tmp0 + tmp3, t13 = tmp0 - tmp3, t11 = tmp1 + tmp2, t12 = tmp1 - tmp2;
    int64_t o0 = in[7 * s], o1 = in[5 * s], o2 = in[3 * s], o3 = in[1 * s];
    int64_t y1 = o0 + o3, y2 = o1 + o2, y3 = o0 + o2, y4 = o1 + o3;
    int64_t y5 = (y3 + y4) * F(1.175875602);
    o0 *= F(0.298631336);
    o1 *= F(2.053119869);
    o2 *= F(3.072711026);
    o3 *= F(1.501321110);
    y1 *= -F(0.899976223);
    y2 *= -F(2.562915447);
    y3 = y3 * -F(1.961570560) + y5;
    y4 = y4 * -F(0.390180644) + y5;
    o0 += y1 + y3;
    o1 += y2 + y4;
    o2 += y2 + y3;
    o3 += y1 + y4;
    out[0] = DESCALE(t10 + o3, shift);
    out[7] = DESCALE(t10 - o3, shift);
    out[1] = DESCALE(t11 + o2, shift);
    out[6] = DESCALE(t11 - o2, shift);
    out[2] = DESCALE(t12 + o1, shift);
    out[5] = DESCALE(t12 - o1, shift);
    out[3] = DESCALE(t13 + o0, shift);
    out[4] = DESCALE(t13 - o0, shift);
}

static unsigned char clamp255(int64_t v)
{
    return (unsigned char)(v < 0 ? 0 : v > 255 ? 255 : v);
}

/* The block's 8 x 8 samples (level-shifted by 128) at out, stride apart. */
static void idct_block(const int16_t *coef, const uint16_t *q, unsigned char *out,
                       size_t stride)
{
    int64_t in[64], work[64], col[8], row[8];
    int ac = 0;
    for (int k = 1; k < 64; k++) ac |= coef[k];
    if (!ac) {
        /* DC alone: both passes give (DC q + 4) >> 3 everywhere, exactly
           what the full flow graph computes from zeros. */
        unsigned char v = clamp255((((int64_t)coef[0] * q[0] + 4) >> 3) + 128);
        for (int y = 0; y < 8; y++) memset(out + (size_t)y * stride, v, 8);
        return;
    }
    for (int k = 0; k < 64; k++) in[k] = (int64_t)coef[k] * q[k];
    for (int x = 0; x < 8; x++) {  /* columns */
        idct8(in + x, 8, col, CONST_BITS - PASS1_BITS);
        for (int y = 0; y < 8; y++) work[8 * y + x] = col[y];
    }
    for (int y = 0; y < 8; y++) {  /* rows */
        idct8(work + 8 * y, 1, row, CONST_BITS + PASS1_BITS + 3);
        for (int x = 0; x < 8; x++) out[(size_t)y * stride + (size_t)x] = clamp255(row[x] + 128);
    }
}

/* A component's samples: every block transformed into a bw x bh grid of
   8 x 8, of which its w x h_px are kept. */
static int component_samples(Jpeg *j, Component *k)
{
    if (!j->quant_defined[k->tq]) return fail(j, "a component's quantization table never defined");
    size_t W = (size_t)k->bw * 8, H = (size_t)k->bh * 8;
    unsigned char *all = QR_MALLOC(W * H);
    k->px = QR_MALLOC((size_t)k->w * (size_t)k->h_px);
    if (!all || !k->px) {
        QR_FREE(all);
        return fail(j, "out of memory");
    }
    for (size_t by = 0; by < (size_t)k->bh; by++)
        for (size_t bx = 0; bx < (size_t)k->bw; bx++)
            idct_block(k->coef + 64 * (by * (size_t)k->bw + bx), j->quant[k->tq],
                       all + 8 * by * W + 8 * bx, W);
    for (size_t y = 0; y < (size_t)k->h_px; y++)
        memcpy(k->px + y * (size_t)k->w, all + y * W, (size_t)k->w);
    QR_FREE(all);
    return 0;
}

/* Row y of component k upsampled to the image's W pixels into out, as
   libjpeg's defaults do (jdsample.c): for a ratio of 2 across (and 2 or 1
   down), or of 2 down alone, the triangular filter, nearer sample 3/4,
   farther 1/4, with its rounding biases, edges repeated (across only where
   the component is wider than 2 samples); for other ratios each sample
   repeated. */
static void upsample_row(const Component *k, int rx, int ry, int y, int W, unsigned char *out)
{
    const unsigned char *p = k->px;
    int w = k->w, h = k->h_px, sy = y / ry;
    const unsigned char *near = p + (size_t)sy * (size_t)w;
    /* The row beyond: above for the upper output row of a pair, below for
       the lower, the edge's own at the edges. */
    int ny = y % 2 ? (sy + 1 < h ? sy + 1 : h - 1) : (sy > 0 ? sy - 1 : 0);
    const unsigned char *far = p + (size_t)ny * (size_t)w;
    if (rx == 1 && ry == 1) {
        memcpy(out, near, (size_t)W);
    } else if (rx == 1 && ry == 2) {  /* h1v2: (3 near + far + 1 or 2) / 4, down */
        for (int x = 0; x < W; x++) out[x] = (unsigned char)((3 * near[x] + far[x] + (y % 2 ? 2 : 1)) >> 2);
    } else if (rx != 2 || (ry != 1 && ry != 2) || w <= 2) {  /* each sample repeated */
        for (int x = 0; x < W; x++) out[x] = near[x / rx];
    } else {
        /* h2v1 on the row itself, h2v2 on the row sums 3 near + far: the
           farther neighbour across is the one before for an even x, after
           for an odd; the first and last outputs take their sample alone. */
        int v2 = ry == 2;
        for (int x = 0; x < W; x++) {
            int sx = x / 2, nx = x % 2 ? sx + 1 : sx - 1;
            int here = v2 ? 3 * near[sx] + far[sx] : near[sx];
            if (x == 0 || (sx == w - 1 && x % 2)) {
                out[x] = (unsigned char)(v2 ? (4 * here + (x ? 7 : 8)) >> 4 : here);
                continue;
            }
            if (nx >= w) nx = w - 1;
            int there = v2 ? 3 * near[nx] + far[nx] : near[nx];
            out[x] = (unsigned char)(v2 ? (3 * here + there + (x % 2 ? 7 : 8)) >> 4
                                        : (3 * here + there + (x % 2 ? 2 : 1)) >> 2);
        }
    }
}

/* An arithmetic shift right by 16, as libjpeg's RIGHT_SHIFT. */
static int32_t shift16(int32_t v)
{
    return v >= 0 ? v >> 16 : -(int32_t)((-(int64_t)v + 65535) >> 16);
}

/* The image's pixels: grey, or RGB from YCbCr with libjpeg's tables
   (jdcolor.c: 16-bit fixed point, R = Y + 1.402 Cr', G = Y - 0.34414 Cb'
   - 0.71414 Cr', B = Y + 1.772 Cb', Cb' = Cb - 128), or RGB as stored. */
static int pixels(Jpeg *j, qrJ_Image *img)
{
    int rgb = j->ncomp == 3 && ((j->adobe && j->transform == 0) ||
              (!j->adobe && !j->jfif && j->comp[0].id == 'R' && j->comp[1].id == 'G' &&
               j->comp[2].id == 'B'));
    size_t n = (size_t)j->width * (size_t)j->height;
    img->v = QR_MALLOC(n * (size_t)j->ncomp + 1);
    if (!img->v) return fail(j, "out of memory");
    img->width = j->width;
    img->height = j->height;
    img->channels = j->ncomp;
    /* libjpeg's tables of the four products, Cb' and Cr' from -128 on. */
    int32_t cr_r[256], cb_b[256], cr_g[256], cb_g[256];
    const int32_t half = 1 << 15;
    for (int i = 0; i < 256; i++) {
        int32_t x = i - 128;
        cr_r[i] = shift16((int32_t)(1.40200 * 65536 + 0.5) * x + half);
        cb_b[i] = shift16((int32_t)(1.77200 * 65536 + 0.5) * x + half);
        cr_g[i] = -(int32_t)(0.71414 * 65536 + 0.5) * x;
        cb_g[i] = -(int32_t)(0.34414 * 65536 + 0.5) * x + half;
    }
    size_t W = (size_t)j->width;
    unsigned char *row = QR_MALLOC(3 * W + 1);
    if (!row) return fail(j, "out of memory");
    for (int y = 0; y < j->height; y++) {
        for (int c = 0; c < j->ncomp; c++)
            upsample_row(&j->comp[c], j->hmax / j->comp[c].h, j->vmax / j->comp[c].v, y,
                         j->width, row + (size_t)c * W);
        unsigned char *o = img->v + (size_t)y * W * (size_t)j->ncomp;
        const unsigned char *Y = row, *cb = row + W, *cr = row + 2 * W;
        for (size_t x = 0; x < W; x++, o += j->ncomp) {
            if (j->ncomp == 1) {
                o[0] = Y[x];
            } else if (rgb) {
                o[0] = Y[x], o[1] = cb[x], o[2] = cr[x];
            } else {
                o[0] = clamp255(Y[x] + cr_r[cr[x]]);
                o[1] = clamp255(Y[x] + shift16(cb_g[cb[x]] + cr_g[cr[x]]));
                o[2] = clamp255(Y[x] + cb_b[cb[x]]);
            }
        }
    }
    QR_FREE(row);
    return 0;
}

/* ---- The file --------------------------------------------------------------- */

static void jpeg_free(Jpeg *j)
{
    for (int c = 0; c < 3; c++) {
        QR_FREE(j->comp[c].coef);
        QR_FREE(j->comp[c].px);
    }
}

/* Marker segments from SOI to EOI; 0 once the image is decoded. */
static int read_file(Jpeg *j, qrJ_Image *img)
{
    if (j->end - j->p < 2 || j->p[0] != 0xFF || j->p[1] != 0xD8) return fail(j, "not a JPEG");
    j->p += 2;
    int scans = 0;
    for (;;) {
        while (j->p < j->end && *j->p == 0xFF && j->p + 1 < j->end && j->p[1] == 0xFF) j->p++;
        if (j->end - j->p < 2) return fail(j, "the file ends before its end marker (EOI)");
        if (j->p[0] != 0xFF) return fail(j, "data where a marker should be");
        int m = j->p[1];
        j->p += 2;
        if (m == 0xD9) break;  /* EOI */
        if (m >= 0xD0 && m <= 0xD7) return fail(j, "a restart marker outside a scan");
        if (m == 0x01 || m == 0xD8) continue;  /* TEM, a stray SOI: no segment */
        if (j->end - j->p < 2) return fail(j, "a marker segment cut short");
        size_t len = be16(j->p);
        if (len < 2) return fail(j, "a marker segment of length 0 or 1");
        if ((size_t)(j->end - j->p) < len) return fail(j, "a marker segment cut short");
        const unsigned char *s = j->p + 2;
        size_t n = len - 2;
        j->p += len;
        int rc = 0;
        if (m == 0xC0 || m == 0xC1 || m == 0xC2) {
            j->progressive = m == 0xC2;
            rc = read_sof(j, s, n);
        } else if (m == 0xC3 || m == 0xC7 || m == 0xCB || m == 0xCF) {
            return fail(j, "a lossless JPEG, not read");
        } else if (m == 0xC5 || m == 0xC6 || m == 0xCD || m == 0xCE || m == 0xDE || m == 0xDF) {
            return fail(j, "a hierarchical JPEG, not read");
        } else if (m == 0xC9 || m == 0xCA || m == 0xCC) {
            return fail(j, "an arithmetic-coded JPEG, not read");
        } else if (m == 0xC4) {
            rc = read_dht(j, s, n);
        } else if (m == 0xDB) {
            rc = read_dqt(j, s, n);
        } else if (m == 0xDD) {
            if (n != 2) return fail(j, "a restart interval (DRI) of a wrong length");
            j->restart = (int)be16(s);
        } else if (m == 0xDC) {
            return fail(j, "a DNL marker (the height given after the scan), not read");
        } else if (m == 0xDA) {
            rc = read_scan(j, s, n);
            scans++;
        } else if (m >= 0xE0 && m <= 0xEF) {
            read_app(j, m, s, n);
        } /* COM (FE) and the others: skipped */
        if (rc) return -1;
    }
    if (!scans) return fail(j, "a JPEG without a scan");
    for (int c = 0; c < j->ncomp; c++)
        if (component_samples(j, &j->comp[c])) return -1;
    return pixels(j, img);
}

int qrJ_decode(const unsigned char *data, size_t len, qrJ_Image *img, const char **why)
{
    Jpeg *j = qrU_calloc(1, sizeof *j);
    memset(img, 0, sizeof *img);
    if (!j) {
        *why = "out of memory";
        return QR_ENOMEM;
    }
    j->p = data;
    j->end = data + len;
    j->len = len;
    int rc = read_file(j, img) ? (strcmp(j->why, "out of memory") ? QR_EINPUT : QR_ENOMEM) : QR_OK;
    *why = j->why;
    jpeg_free(j);
    QR_FREE(j);
    if (rc != QR_OK) qrJ_free(img);
    return rc;
}

void qrJ_free(qrJ_Image *img)
{
    QR_FREE(img->v);
    memset(img, 0, sizeof *img);
}
