/* inflate.c - gzip files (RFC 1952) for the loader, and zlib streams (RFC
   1950) as PNG images hold them: the DEFLATE data in them (RFC 1951)
   decoded, their CRC-32 or Adler-32 checked.

   Written to be small and checkable first: a canonical Huffman code is
   kept as the count of codes of each length and the symbols in code
   order, exactly as RFC 1951 section 3.2.2 defines it, and decoded one bit
   at a time. One table makes it fast without a second decoder to trust:
   the codes of at most FASTBITS bits, the most frequent by construction,
   looked up by the next FASTBITS bits at once; a longer code, or the last
   bits of the input, take the bit-by-bit way. Every read is bounded by the
   input's end and every write by the output's bound, so a truncated or
   hostile stream ends in an error with a reason, never a read or write out
   of bounds. */
/* pthread_once: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <errno.h>
#include <pthread.h>
#include <string.h>

#include "qr_internal.h"

#define MAXBITS 15     /* the longest code */
#define MAXLCODES 288  /* literal/length symbols, 286 used and 2 reserved */
#define MAXDCODES 30   /* distance symbols */
#define FASTBITS 9     /* the codes looked up at once: up to this length */

#define WINDOW 32768          /* the farthest a match reaches back */
#define PIECE (1 << 20)       /* what a stream hands its reader at a time */

typedef struct Inflate {
    const unsigned char *in;
    size_t n, pos;           /* input bytes, and the next one to read */
    uint32_t bitbuf;         /* bits not yet used, the low ones first: */
    int bitcnt;              /* up to 32, whole bytes read ahead among them */
    unsigned char *out;      /* QR_MALLOC'd, grown by doubling */
    size_t len, cap, max;    /* bytes written, allocated, allowed in all */
    size_t end;              /* what of cap may be written (room) */
    const char *why;         /* set by the first error */
    /* A stream (qrZ_gunzip_to): out holds the last WINDOW bytes given to
       sink and those since; base counts the bytes dropped before out[0]. */
    int (*sink)(void *ud, const unsigned char *p, size_t n);
    void *ud;
    size_t base;
    size_t mark;             /* out[mark ..] not yet in crc nor given away */
    uint32_t crc;            /* the member's CRC-32 up to mark */
} Inflate;

typedef struct Huffman {
    short count[MAXBITS + 1];  /* codes of each length; count[0] unused */
    short symbol[MAXLCODES];   /* the symbols, by code */
    /* For the next FASTBITS bits b (the first in the lowest place), the
       code they begin with if it has at most FASTBITS bits: its symbol
       times 16 plus its length; 0 if it is longer or absent. */
    unsigned short fast[1 << FASTBITS];
} Huffman;

static int fail(Inflate *s, const char *why)
{
    if (!s->why) s->why = why;
    return -1;
}

/* The next need bits, the first read in the lowest place (RFC 1951 3.1.1). */
static uint32_t bits(Inflate *s, int need)
{
    uint32_t v = s->bitbuf;
    while (s->bitcnt < need) {
        if (s->pos >= s->n) {
            fail(s, "the data ends inside a block");
            return 0;
        }
        v |= (uint32_t)s->in[s->pos++] << s->bitcnt;
        s->bitcnt += 8;
    }
    s->bitbuf = (uint32_t)((uint64_t)v >> need);
    s->bitcnt -= need;
    return v & (uint32_t)((1ull << need) - 1);
}

static const char stopped[] = "stopped by its reader";

/* The bytes since mark into the member's CRC and, in a stream, to the
   sink; then (slide 1) all but the last WINDOW of out dropped. 0, or -1
   if the sink said stop. */
static int drain(Inflate *s, int slide)
{
    if (s->len > s->mark) {
        s->crc = qrZ_crc32(s->crc, s->out + s->mark, s->len - s->mark);
        if (s->sink && s->sink(s->ud, s->out + s->mark, s->len - s->mark))
            return fail(s, stopped);
        s->mark = s->len;
    }
    if (slide && s->len > WINDOW) {
        memmove(s->out, s->out + s->len - WINDOW, WINDOW);
        s->base += s->len - WINDOW;
        s->len = s->mark = WINDOW;
    }
    return 0;
}

/* Room for need more bytes of output: 0, or -1 past the bound. out[len ..
   end) is free, and end is never past max - base. A stream, once out is
   at its largest (WINDOW + PIECE), drains it instead of growing it. */
static int room(Inflate *s, size_t need)
{
    if (s->end - s->len >= need) return 0;
    if (s->sink && s->cap >= WINDOW + PIECE) {
        if (drain(s, 1)) return -1;
        s->end = s->cap < s->max - s->base ? s->cap : s->max - s->base;
        if (s->end - s->len >= need) return 0;
    }
    if (need > s->max - s->base - s->len) return fail(s, "it expands past the size qmcrad reads");
    size_t cap = s->cap ? 2 * s->cap : 1 << 16;
    if (s->sink && cap > WINDOW + PIECE) cap = WINDOW + PIECE;
    if (cap < s->len + need) cap = s->len + need;
    if (cap > s->max - s->base) cap = s->max - s->base;
    unsigned char *b = QR_REALLOC(s->out, cap);
    if (!b) return fail(s, "out of memory");
    s->out = b;
    s->cap = s->end = cap;
    return 0;
}

static int put(Inflate *s, unsigned char c)
{
    if (room(s, 1)) return -1;
    s->out[s->len++] = c;
    return 0;
}

/* To the next byte boundary: the bits left of the current byte dropped,
   the whole bytes read ahead given back. */
static void to_byte(Inflate *s)
{
    s->pos -= (size_t)(s->bitcnt / 8);
    s->bitbuf = 0;
    s->bitcnt = 0;
}

/* A stored block: LEN, its complement NLEN, LEN bytes (3.2.4). */
static int stored(Inflate *s)
{
    to_byte(s);
    if (s->n - s->pos < 4) return fail(s, "the data ends inside a block");
    unsigned len = s->in[s->pos] | (unsigned)s->in[s->pos + 1] << 8;
    unsigned nlen = s->in[s->pos + 2] | (unsigned)s->in[s->pos + 3] << 8;
    s->pos += 4;
    if (len != (~nlen & 0xffff)) return fail(s, "a stored block's length is corrupt");
    if (s->n - s->pos < len) return fail(s, "the data ends inside a block");
    for (unsigned k = 0; k < len; k++)
        if (put(s, s->in[s->pos++])) return -1;
    return 0;
}

/* The code of n lengths: counts and symbols. 0, or -1 if the lengths ask
   for more codes than there are (over-subscribed); an incomplete code is
   kept, and a bit pattern it lacks is an error where it is met. */
static int build(Huffman *h, const short *length, int n)
{
    short offs[MAXBITS + 1];
    memset(h->count, 0, sizeof h->count);
    for (int k = 0; k < n; k++) h->count[length[k]]++;
    int left = 1;
    for (int len = 1; len <= MAXBITS; len++) {
        left = 2 * left - h->count[len];
        if (left < 0) return -1;
    }
    offs[1] = 0;
    for (int len = 1; len < MAXBITS; len++) offs[len + 1] = (short)(offs[len] + h->count[len]);
    for (int k = 0; k < n; k++)
        if (length[k]) h->symbol[offs[length[k]]++] = (short)k;
    /* The short codes in order, as decode counts them: code is the next
       code of length len (first bit highest); the stream sends it first
       bit first, i.e. reversed in b, whose higher bits are any. */
    memset(h->fast, 0, sizeof h->fast);
    int code = 0, index = 0;
    for (int len = 1; len <= FASTBITS; len++, code <<= 1)
        for (int k = 0; k < h->count[len]; k++, code++, index++) {
            int b = 0;
            for (int i = 0; i < len; i++) b |= (code >> i & 1) << (len - 1 - i);
            for (; b < 1 << FASTBITS; b += 1 << len)
                h->fast[b] = (unsigned short)(h->symbol[index] << 4 | len);
        }
    return 0;
}

/* One symbol: the codes of each length are consecutive integers, and the
   first of length len + 1 is twice the one after the last of length len.
   A short code comes from the table, once FASTBITS bits are at hand. */
static int decode(Inflate *s, const Huffman *h)
{
    while (s->bitcnt <= 24 && s->pos < s->n) {  /* read ahead, whole bytes */
        s->bitbuf |= (uint32_t)s->in[s->pos++] << s->bitcnt;
        s->bitcnt += 8;
    }
    if (s->bitcnt >= FASTBITS) {
        unsigned e = h->fast[s->bitbuf & ((1u << FASTBITS) - 1)];
        if (e) {
            s->bitbuf >>= e & 15;
            s->bitcnt -= (int)(e & 15);
            return (int)(e >> 4);
        }
    }
    int code = 0, first = 0, index = 0;
    for (int len = 1; len <= MAXBITS; len++) {
        code |= (int)bits(s, 1);
        if (s->why) return -1;
        int count = h->count[len];
        if (code - first < count) return h->symbol[index + code - first];
        index += count;
        first = (first + count) << 1;
        code <<= 1;
    }
    return fail(s, "a code that the block's table does not have");
}

/* Literals and length/distance pairs up to the end-of-block symbol. */
static int codes(Inflate *s, const Huffman *lit, const Huffman *dist)
{
    static const short lbase[29] = {3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19,
                                    23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115,
                                    131, 163, 195, 227, 258};
    static const short lext[29] = {0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2,
                                   2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0};
    static const unsigned short dbase[30] = {
        1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385,
        513, 769, 1025, 1537, 2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577};
    static const short dext[30] = {0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6,
                                   6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12,
                                   13, 13};
    for (;;) {
        int sym = decode(s, lit);
        if (sym < 0) return -1;
        if (sym < 256) {
            if (put(s, (unsigned char)sym)) return -1;
        } else if (sym == 256) {
            return 0;
        } else {
            sym -= 257;
            if (sym >= 29) return fail(s, "a length symbol past 285");
            size_t len = (size_t)lbase[sym] + bits(s, lext[sym]);
            int d = decode(s, dist);
            if (d < 0) return -1;
            if (d >= 30) return fail(s, "a distance symbol past 29");
            size_t back = (size_t)dbase[d] + bits(s, dext[d]);
            if (s->why) return -1;
            if (back > s->len) return fail(s, "a distance back past the start");
            if (room(s, len)) return -1;
            unsigned char *to = s->out + s->len;
            const unsigned char *from = to - back;
            if (back >= len) memcpy(to, from, len);
            else  /* overlapping: forwards, a byte at a time, repeating them */
                for (size_t k = 0; k < len; k++) to[k] = from[k];
            s->len += len;
        }
    }
}

/* A block of the fixed codes (3.2.6). */
static int fixed(Inflate *s)
{
    short length[MAXLCODES];
    Huffman lit, dist;
    int k = 0;
    for (; k < 144; k++) length[k] = 8;
    for (; k < 256; k++) length[k] = 9;
    for (; k < 280; k++) length[k] = 7;
    for (; k < MAXLCODES; k++) length[k] = 8;
    build(&lit, length, MAXLCODES);
    for (k = 0; k < MAXDCODES; k++) length[k] = 5;
    build(&dist, length, MAXDCODES);
    return codes(s, &lit, &dist);
}

/* A block of codes of its own (3.2.7): the lengths of the code-length
   code, then the literal/length and distance lengths in that code, with
   16 repeating the last length 3-6 times and 17, 18 runs of zeros. */
static int dynamic(Inflate *s)
{
    static const short order[19] = {16, 17, 18, 0, 8, 7, 9, 6, 10, 5,
                                    11, 4, 12, 3, 13, 2, 14, 1, 15};
    short length[MAXLCODES + MAXDCODES];
    Huffman lencode, lit, dist;
    int nlen = (int)bits(s, 5) + 257, ndist = (int)bits(s, 5) + 1,
        ncode = (int)bits(s, 4) + 4;
    if (s->why) return -1;
    if (nlen > 286 || ndist > 30) return fail(s, "a block with too many codes");
    memset(length, 0, sizeof length);
    for (int k = 0; k < ncode; k++) length[order[k]] = (short)bits(s, 3);
    if (s->why) return -1;
    if (build(&lencode, length, 19)) return fail(s, "a corrupt code-length code");
    for (int k = 0; k < nlen + ndist;) {
        int sym = decode(s, &lencode);
        if (sym < 0) return -1;
        if (sym < 16) {
            length[k++] = (short)sym;
            continue;
        }
        short v = 0;
        int rep;
        if (sym == 16) {
            if (k == 0) return fail(s, "a repeat with no length before it");
            v = length[k - 1];
            rep = 3 + (int)bits(s, 2);
        } else {
            rep = sym == 17 ? 3 + (int)bits(s, 3) : 11 + (int)bits(s, 7);
        }
        if (s->why) return -1;
        if (k + rep > nlen + ndist) return fail(s, "code lengths past the count");
        while (rep--) length[k++] = v;
    }
    if (length[256] == 0) return fail(s, "a block without an end code");
    if (build(&lit, length, nlen) || build(&dist, length + nlen, ndist))
        return fail(s, "a corrupt code table");
    return codes(s, &lit, &dist);
}

/* One DEFLATE stream from s->pos: its blocks up to the last. */
static int inflate_stream(Inflate *s)
{
    int last;
    do {
        last = (int)bits(s, 1);
        int type = (int)bits(s, 2);
        if (s->why) return -1;
        int rc = type == 0 ? stored(s) : type == 1 ? fixed(s)
               : type == 2 ? dynamic(s) : fail(s, "a block of the reserved type 3");
        if (rc) return -1;
    } while (!last);
    to_byte(s);  /* the rest of the last byte is padding */
    return 0;
}

/* t[0]: the byte-at-a-time table of the reflected polynomial; t[j]: a
   byte followed by j zero bytes, so that eight bytes take one step of
   eight lookups ("slicing by 8"), the same CRC. Made once (a PNG checks
   every chunk). */
static uint32_t crc_table[8][256];
static pthread_once_t crc_once = PTHREAD_ONCE_INIT;

static void make_crc_table(void)
{
    uint32_t (*t)[256] = crc_table;
    for (uint32_t k = 0; k < 256; k++) {
        uint32_t c = k;
        for (int b = 0; b < 8; b++) c = c & 1 ? 0xedb88320u ^ (c >> 1) : c >> 1;
        t[0][k] = c;
    }
    for (int j = 1; j < 8; j++)
        for (int k = 0; k < 256; k++) t[j][k] = t[j - 1][k] >> 8 ^ t[0][t[j - 1][k] & 0xff];
}

uint32_t qrZ_crc32(uint32_t crc, const unsigned char *p, size_t n)
{
    pthread_once(&crc_once, make_crc_table);
    const uint32_t (*t)[256] = (const uint32_t(*)[256])crc_table;
    crc = ~crc;
    for (; n >= 8; n -= 8, p += 8) {
        crc ^= p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
        crc = t[7][crc & 0xff] ^ t[6][crc >> 8 & 0xff] ^ t[5][crc >> 16 & 0xff] ^
              t[4][crc >> 24] ^ t[3][p[4]] ^ t[2][p[5]] ^ t[1][p[6]] ^ t[0][p[7]];
    }
    for (; n; n--) crc = t[0][(crc ^ *p++) & 0xff] ^ (crc >> 8);
    return ~crc;
}

uint32_t qrZ_adler32(uint32_t adler, const unsigned char *p, size_t n)
{
    uint32_t a = adler & 0xffff, b = adler >> 16;
    for (size_t k = 0; k < n; k++) {
        a = (a + p[k]) % 65521;  /* the largest prime below 2^16 */
        b = (b + a) % 65521;
    }
    return b << 16 | a;
}

static uint32_t le32(const unsigned char *p)
{
    return p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* One member's header (RFC 1952 2.3): past it, or -1. */
static int gzip_header(Inflate *s)
{
    const unsigned char *p = s->in;
    size_t start = s->pos;
    if (p[s->pos] != 0x1f || (s->n - s->pos >= 2 && p[s->pos + 1] != 0x8b))
        return fail(s, s->pos ? "bytes after the last member" : "not gzip data");
    if (s->n - s->pos < 10) return fail(s, "a header cut short");
    if (p[s->pos + 2] != 8) return fail(s, "a compression method other than deflate");
    int flags = p[s->pos + 3];
    if (flags & 0xe0) return fail(s, "reserved header flags set");
    s->pos += 10;
    if (flags & 4) {  /* FEXTRA: XLEN bytes */
        if (s->n - s->pos < 2) return fail(s, "a header cut short");
        size_t xlen = p[s->pos] | (size_t)p[s->pos + 1] << 8;
        s->pos += 2;
        if (s->n - s->pos < xlen) return fail(s, "a header cut short");
        s->pos += xlen;
    }
    for (int f = 8; f <= 16; f += 8)  /* FNAME, FCOMMENT: zero-terminated */
        if (flags & f) {
            while (s->pos < s->n && p[s->pos]) s->pos++;
            if (s->pos++ >= s->n) return fail(s, "a header cut short");
        }
    if (flags & 2) {  /* FHCRC: the CRC-32 of the header's bytes before it, low half */
        if (s->n - s->pos < 2) return fail(s, "a header cut short");
        uint32_t want = p[s->pos] | (uint32_t)p[s->pos + 1] << 8;
        if ((qrZ_crc32(0, p + start, s->pos - start) & 0xffff) != want)
            return fail(s, "a header whose CRC16 (FHCRC) does not match");
        s->pos += 2;
    }
    return 0;
}

/* The caller's answer from a finished decode: the bytes, or the error
   with its reason and nothing allocated. */
static int finish(Inflate *s, unsigned char **out, size_t *len, const char **why)
{
    if (s->why) {
        QR_FREE(s->out);
        *why = s->why;
        return strcmp(s->why, "out of memory") ? QR_EINPUT : QR_ENOMEM;
    }
    *out = s->out;
    *len = s->len;
    return QR_OK;
}

/* Every member from s->pos on, each CRC-32 and size checked (drained at
   its end: into the CRC, and to a stream's sink). */
static void members(Inflate *s)
{
    while (s->pos < s->n && !s->why) {
        size_t start = s->base + s->len;
        s->crc = 0;
        s->mark = s->len;
        if (gzip_header(s) || inflate_stream(s) || drain(s, 0)) break;
        if (s->n - s->pos < 8) {
            fail(s, "the data ends before the member's CRC and size");
            break;
        }
        if (le32(s->in + s->pos) != s->crc)
            fail(s, "its CRC-32 does not match the data");
        else if (le32(s->in + s->pos + 4) != (uint32_t)(s->base + s->len - start))
            fail(s, "its size field does not match the data");
        s->pos += 8;
    }
    if (s->pos == 0 && !s->why) fail(s, "an empty file");
}

int qrZ_gunzip(const unsigned char *in, size_t n, size_t max, unsigned char **out,
               size_t *len, const char **why)
{
    Inflate s = {.in = in, .n = n, .max = max};
    /* The last member's size field, ISIZE, as a hint for the first block
       (one member: the whole output, never grown and copied), if it is
       within what DEFLATE can expand n bytes to (1032:1). Only a hint: a
       wrong one costs memory or a regrowth, never a wrong answer. */
    if (n >= 18) {
        size_t hint = le32(in + n - 4);
        if (hint > 0 && hint <= max && hint / 1032 <= n && (s.out = QR_MALLOC(hint)))
            s.cap = s.end = hint;
    }
    members(&s);
    return finish(&s, out, len, why);
}

int qrZ_gunzip_to(const unsigned char *in, size_t n, size_t max,
                  int (*sink)(void *ud, const unsigned char *p, size_t n), void *ud,
                  const char **why)
{
    Inflate s = {.in = in, .n = n, .max = max, .sink = sink, .ud = ud};
    members(&s);
    QR_FREE(s.out);
    *why = s.why ? s.why : "";
    return !s.why ? QR_OK : s.why == stopped ? QRZ_STOPPED
         : strcmp(s.why, "out of memory") ? QR_EINPUT : QR_ENOMEM;
}

/* ---- A stream inflated beside its reader ------------------------------------ */

#define SLOTS 3  /* pieces between the two threads */

/* The pieces between qrZ_gunzip_piped's inflating thread (the producer,
   through pipe_put) and its caller (the consumer): a ring of SLOTS
   buffers of the largest piece, count of them full from head on. */
typedef struct Pipe {
    pthread_mutex_t lock;
    pthread_cond_t more, room;
    unsigned char *slot[SLOTS];
    size_t len[SLOTS], head, count;
    int done, stop, rc;
    const char *why;
    const unsigned char *in;
    size_t n, max;
} Pipe;

static int pipe_put(void *ud, const unsigned char *p, size_t n)
{
    Pipe *q = ud;
    pthread_mutex_lock(&q->lock);
    while (q->count == SLOTS && !q->stop) pthread_cond_wait(&q->room, &q->lock);
    int stop = q->stop;
    size_t i = (q->head + q->count) % SLOTS;
    pthread_mutex_unlock(&q->lock);
    if (stop) return 1;
    memcpy(q->slot[i], p, n);  /* slot i is the producer's until counted */
    q->len[i] = n;
    pthread_mutex_lock(&q->lock);
    q->count++;
    pthread_cond_signal(&q->more);
    pthread_mutex_unlock(&q->lock);
    return 0;
}

static void *pipe_inflate(void *arg)
{
    Pipe *q = arg;
    const char *why = "";
    int rc = qrZ_gunzip_to(q->in, q->n, q->max, pipe_put, q, &why);
    pthread_mutex_lock(&q->lock);
    q->rc = rc;
    q->why = why;
    q->done = 1;
    pthread_cond_signal(&q->more);
    pthread_mutex_unlock(&q->lock);
    return NULL;
}

int qrZ_gunzip_piped(const unsigned char *in, size_t n, size_t max,
                     int (*sink)(void *ud, const unsigned char *p, size_t n), void *ud,
                     const char **why)
{
    Pipe q;
    memset(&q, 0, sizeof q);
    q.in = in, q.n = n, q.max = max;
    int ok = qrU_cpus() >= 2;
    for (int k = 0; k < SLOTS && ok; k++) ok = (q.slot[k] = QR_MALLOC(WINDOW + PIECE)) != NULL;
    pthread_t tid;
    if (ok) {
        pthread_mutex_init(&q.lock, NULL);
        pthread_cond_init(&q.more, NULL);
        pthread_cond_init(&q.room, NULL);
        ok = pthread_create(&tid, NULL, pipe_inflate, &q) == 0;
        if (!ok) {
            pthread_mutex_destroy(&q.lock);
            pthread_cond_destroy(&q.more);
            pthread_cond_destroy(&q.room);
        }
    }
    if (!ok) {  /* one CPU, or no thread or memory for one: in turn */
        for (int k = 0; k < SLOTS; k++) QR_FREE(q.slot[k]);
        return qrZ_gunzip_to(in, n, max, sink, ud, why);
    }
    int halted = 0;
    for (;;) {
        pthread_mutex_lock(&q.lock);
        while (q.count == 0 && !q.done) pthread_cond_wait(&q.more, &q.lock);
        int empty = q.count == 0;
        size_t i = q.head;
        pthread_mutex_unlock(&q.lock);
        if (empty) break;  /* and done */
        halted = sink(ud, q.slot[i], q.len[i]) != 0;
        pthread_mutex_lock(&q.lock);
        q.head = (q.head + 1) % SLOTS;
        q.count--;
        q.stop = halted;
        pthread_cond_signal(&q.room);
        pthread_mutex_unlock(&q.lock);
        if (halted) break;
    }
    pthread_join(tid, NULL);
    pthread_mutex_destroy(&q.lock);
    pthread_cond_destroy(&q.more);
    pthread_cond_destroy(&q.room);
    for (int k = 0; k < SLOTS; k++) QR_FREE(q.slot[k]);
    *why = halted ? "" : q.why;
    return halted ? QRZ_STOPPED : q.rc;
}

int qrZ_zlib(const unsigned char *in, size_t n, size_t max, unsigned char **out,
             size_t *len, const char **why)
{
    Inflate s = {.in = in, .n = n, .pos = 2, .max = max};
    if (n < 2) fail(&s, "a header cut short");
    else if ((in[0] & 15) != 8 || in[0] >> 4 > 7) fail(&s, "a compression method other than deflate");
    else if ((in[0] << 8 | in[1]) % 31) fail(&s, "a corrupt header (FCHECK)");
    else if (in[1] & 32) fail(&s, "a preset dictionary, which no PNG uses");
    if (!s.why && !inflate_stream(&s)) {
        if (n - s.pos < 4) {
            fail(&s, "the data ends before its Adler-32");
        } else {
            uint32_t want = (uint32_t)in[s.pos] << 24 | (uint32_t)in[s.pos + 1] << 16 |
                            (uint32_t)in[s.pos + 2] << 8 | in[s.pos + 3];
            if (want != qrZ_adler32(1, s.out, s.len))
                fail(&s, "its Adler-32 does not match the data");
            else if (s.pos + 4 != n)
                fail(&s, "bytes after the stream");
        }
    }
    return finish(&s, out, len, why);
}

/* ---- Files that may be gzipped --------------------------------------------- */

int qrZ_read(const char *path, int regular_only, size_t max_line, const char *magic,
             char **buf, size_t *n, int *gz, const char **reason)
{
    int e = qrU_read(path, regular_only, max_line, magic, buf, n);
    size_t pl = strlen(path);
    int named = pl > 3 && !strcmp(path + pl - 3, ".gz");
    *gz = !e && buf && *n >= 2 && (unsigned char)(*buf)[0] == 0x1f &&
          (unsigned char)(*buf)[1] == 0x8b;
    if (!e && buf && named && !*gz) {  /* gzip is known by its magic, not its name */
        QR_FREE(*buf);
        *buf = NULL;
        if (reason) *reason = "named .gz, but not gzip data (no 1f 8b at its start)";
        return QR_READ_GZIP;
    }
    return e;
}

int qrZ_read_text(const char *path, int regular_only, size_t max_line, const char *magic,
                  char **buf, size_t *n, const char **reason)
{
    int gz, e = qrZ_read(path, regular_only, max_line, magic, buf, n, &gz, reason);
    if (e || !gz) return e;
    unsigned char *out;
    size_t len;
    const char *why;
    int rc = qrZ_gunzip((const unsigned char *)*buf, *n, QR_MAX_UNZIPPED, &out,
                        &len, &why);
    QR_FREE(*buf);
    *buf = NULL;
    if (rc == QR_ENOMEM) return ENOMEM;
    if (reason) *reason = why;
    if (rc != QR_OK) return QR_READ_GZIP;
    *buf = (char *)out;
    *n = len;
    e = magic && (len < strlen(magic) || memcmp(out, magic, strlen(magic)))
      ? QR_READ_NOTMAGIC : 0;
    for (size_t k = 0, line = 0; max_line && k < len && !e; k++) {
        line = out[k] == '\n' || out[k] == '\r' ? 0 : line + 1;
        if (line > max_line) e = QR_READ_LONGLINE;
    }
    if (e) {
        QR_FREE(out);
        *buf = NULL;
    }
    return e;
}
