/* qr_internal.h - declarations shared between qmcrad's own files only;
   nothing here is part of the public API in qmcrad.h.

   Conventions. Public names are qr_ (functions qr_noun_verb, types
   qr_Noun, macros QR_). A name shared between the library's files carries
   its module's letter after the prefix, as Lua's luaH_ marks lua_'s
   internals: qrU_ util.c, qrZ_ inflate.c, qrN_ png.c, qrJ_ jpeg.c, qrH_
   halton.c, qrB_ bvh.c, qrE_ elements.c, qrP_ ppm.c, qrT_ texture.c, qrS_
   scene.c, qrO_ outside.c, qrR_ raster.c, qrW_ walk.c (macros QRH_, QRB_,
   QRT_, QRO_).
   A name used in one file only is static and has no prefix.

   Citations. "ALGORITHM.md section N" is a section of docs/ALGORITHM.md,
   the method in the project's words; "[Kel96] 3.1" is a section of the
   paper, and "(3.3)" one of its equations (ALGORITHM.md keeps the paper's
   numbers). Every bracketed key resolves in the reference block at the top
   of qmcrad.c.

   The files and the one way they depend on each other (each uses only
   files below it; qmcrad.h's types are everyone's):

       main.c                  the command line (public API only)
       table.c  compare.c      the element table, written and read; two
       particles.c partial.c   solutions' difference (qmcrad diff); the
                               particle cloud; partials and their merge
       qmcrad.c                qr_solve, its threads, replicas, one traced path
       walk.c                  the scene's quantities, the scheduler, a path
       mesh.c                  a solution as PLY or glTF, for 3D viewers
       obj.c  raster.c         the OBJ/MTL loader; the rasterizer
       scene.c  outside.c      scenes from arrays, their checks; light
                               from outside the scene (the sky, the sun)
       texture.c               textures: decoded, their pyramids, lookups
       elements.c  ppm.c       the element grid of a subdivided triangle;
       png.c  jpeg.c           image files; PNG and JPEG images decoded
       halton.c  bvh.c         the sequences; the ray caster
       util.c  inflate.c       errors, normals, files, memory, the C locale;
                               gzip and zlib data inflated

   The sections below follow that order, bottom up. */
#ifndef QR_INTERNAL_H
#define QR_INTERNAL_H

/* _Alignas, _Static_assert and anonymous aligned memory are C11: a C99
   build would compile with implicit declarations and fail at run time. */
#if !defined(__STDC_VERSION__) || __STDC_VERSION__ < 201112L
#error "qmcrad's library needs a C11 compiler (cc -std=c11): it uses _Alignas and _Static_assert"
#endif

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "qmcrad.h"

/* The same bytes from every compiler: a * b + c is never fused into one
   rounding (an FMA), which clang does by default and gcc outside its ISO
   modes wherever the machine has FMA (-march=native, aarch64). Here in the
   sources, not only in the Makefile, so that copied sources keep it. */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

/* Memory. Every allocation of the library goes through these three, which
   an embedder may define (all three, before compiling the library; or in
   a header named by QR_ALLOC_HEADER, as the tests do for their failing
   allocator). Memory the caller frees (a qr_ReadFn's buffer) pairs with
   QR_FREE. */
#ifdef QR_ALLOC_HEADER
#include QR_ALLOC_HEADER
#endif
#if defined(QR_MALLOC) != defined(QR_FREE) || \
    defined(QR_MALLOC) != defined(QR_REALLOC)
#error "define all of QR_MALLOC, QR_REALLOC and QR_FREE, or none"
#endif
#ifndef QR_MALLOC
#define QR_MALLOC(n) qrU_malloc(n)
#define QR_REALLOC(p, n) qrU_realloc(p, n)
#define QR_FREE(p) free(p)
#define QR_CALLOC(n, size) qrU_sys_calloc(n, size)
#endif
/* The defaults: libc's malloc, realloc and calloc, with blocks of 4 MB and
   more marked for the kernel's huge pages where it has them (Linux's
   MADV_HUGEPAGE): a large scene's job touches hundreds of megabytes for
   the first time, and on a virtual machine a 4 KB page's first touch can
   cost 10 us or more (docs/PERFORMANCE.md, "The job end to end"). */
void *qrU_malloc(size_t n);
void *qrU_realloc(void *p, size_t n);
void *qrU_sys_calloc(size_t n, size_t size);
/* Optional: zeroed memory (qrU_calloc). Without it, QR_MALLOC and a
   memset; with it (libc's calloc by default), large blocks come from the
   system already zero, so the pages a run never writes are never touched
   (the tallies of a large scene: 48 bytes an element a thread). */

/* A broken invariant is a bug in qmcrad, not a user mistake. */
#include <assert.h>
#define QR_ASSERT(c) assert(c)

/* Limits an override of qmcrad.h's could break. */
_Static_assert(QR_MAX_DIMS >= 4 && QR_MAX_DIMS % 2 == 0,
               "a path of j reflections takes 2j + 4 dimensions");
_Static_assert(QR_MAX_DIMS <= 6542,
               "digits are 16-bit: the bases, the first QR_MAX_DIMS primes, "
               "must be below 65536");
_Static_assert(QR_MAX_DIMS <= 4096,
               "the random walk's path i takes QR_MAX_DIMS numbers from "
               "output i * QR_MAX_DIMS of a stream of period 2^48, i < 2^36");
_Static_assert(QR_MAX_VERTICES <= INT32_MAX && QR_MAX_TRIANGLES <= INT32_MAX,
               "vertex and material indices are int32_t");
_Static_assert(QR_MAX_ELEMENTS <= UINT32_MAX,
               "a triangle's first element is a uint32_t (walk.c)");
_Static_assert(QR_MAX_LINE > 0 && QR_MAX_LINE <= 0x7fffffff,
               "a line's length limit is printed as an int");
_Static_assert(QR_MAX_SAMPLES >= 1 && QR_MAX_SAMPLES <= 0x7fffffff,
               "a frame's sample count is printed as an int");
_Static_assert(QR_MAX_IMAGE >= 1 && QR_MAX_IMAGE <= 65536,
               "the rasterizer's 1/256-pixel coordinates of a 2 * "
               "QR_MAX_IMAGE frame are exact in its integer edge functions");
_Static_assert((long long)QR_MAX_COORD >= 1 &&
               (long long)QR_MAX_COORD <= 1000000000000000000LL,
               "coordinates up to 1e18 keep the BVH's float boxes and its "
               "float pre-test's products far from overflow");

/* ---- util.c: the bottom layer ------------------------------------------- */

/* Fills *err (if not NULL) with code and the message; returns code. */
int qrU_error(qr_Error *err, int code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* n = the unit normal of the triangle (a, b, c), counter-clockwise front,
   or 0 if it is degenerate; returns |(b - a) x (c - a)|, twice its area. */
double qrU_unit_normal(const double a[3], const double b[3], const double c[3],
                       double n[3]);

/* FNV-1a of n bytes, its high bits folded into the low ones: for the
   loader's and scene.c's open-addressing tables. */
uint64_t qrU_hash(const void *data, size_t n);

/* A checksum of a byte stream, eight bytes a step (state files; FNV takes
   one): the same value on every machine. init, add the bytes in any
   pieces, end. */
typedef struct qrU_Check {
    uint64_t h, n;
    unsigned char tail[8];
} qrU_Check;
void qrU_check_init(qrU_Check *c);
void qrU_check_add(qrU_Check *c, const void *data, size_t n);
uint64_t qrU_check_end(qrU_Check *c);

/* 128-bit power sums (qr_Sum): exact integer arithmetic, so that sums of
   deposits do not depend on the order of the additions. Subtraction is
   modulo 2^128 (a merge takes back what it added). */
static inline void qrU_sum_add(qr_Sum *a, qr_Sum b)
{
    a->lo += b.lo;
    a->hi += b.hi + (a->lo < b.lo);
}
static inline void qrU_sum_sub(qr_Sum *a, qr_Sum b)
{
    a->hi -= b.hi + (a->lo < b.lo);
    a->lo -= b.lo;
}
/* x >= 0 below 2^127 rounded to the nearest integer (halves up). Exact
   from 2^52 on, where every double is an integer: x = M 2^k, and the low
   half (M 2^k) mod 2^64 has at most 53 significant bits. */
static inline qr_Sum qrU_sum_of(double x)
{
    if (x < 0x1p52) return (qr_Sum){(uint64_t)(x + 0.5), 0};
    double hi = (double)(uint64_t)(x * 0x1p-64);  /* x 2^-64 exact: floor */
    return (qr_Sum){(uint64_t)(x - hi * 0x1p64), (uint64_t)hi};
}
/* s correctly rounded to a double (to nearest, ties to even). */
double qrU_sum_double(qr_Sum s);
/* s in decimal into buf (40 bytes: 2^128 has 39 digits); returns buf. */
char *qrU_sum_format(qr_Sum s, char buf[40]);
/* The decimal digits at p (at most 39, below 2^128) into *s: the first
   character after them, or NULL if there are none or too many. */
const char *qrU_sum_scan(const char *p, qr_Sum *s);

/* The whole NUL-terminated decimal s ([+-]digits[.digits][e[+-]digits])
   as strtod would read it, bit for bit, where a short exact computation
   decides it (decimal.c: at most 15 significant digits and a power of ten
   within 10^+-22, one correctly rounded operation; else up to 19 digits,
   one 64-bit product whose bits decide the rounding): 0 and *x; -1 for
   anything else (more digits, a near tie, a subnormal), for strtod. */
int qrU_decimal(const char *s, double *x);

/* x as printf's "%.9g" writes it in the "C" locale, NUL-terminated, into
   out (32 bytes at least); its length. Nine digits by 64-bit integer
   arithmetic where that decides the rounding; snprintf, in the caller's
   locale (qrU_locale_begin for "C"), where x lies within 2^-31 of the
   ninth digit's tie or is infinite or NaN (decimal.c). */
int qrU_g9(double x, char *out);

/* 3-vectors: a . b; a x b into c; v scaled to length 1 (0, or -1 and v
   unchanged if its length is 0 or not finite). */
static inline double qrU_dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
static inline void qrU_cross3(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}
static inline int qrU_normalize3(double v[3])
{
    double l = sqrt(qrU_dot3(v, v));
    if (!(l > 0) || !isfinite(l)) return -1;
    for (int k = 0; k < 3; k++) v[k] /= l;
    return 0;
}

/* Seconds on a monotonic clock, for the timings a solution reports. */
double qrU_seconds(void);

/* n * size zeroed bytes from QR_MALLOC, or NULL (also if n * size
   overflows). Free with QR_FREE. */
void *qrU_calloc(size_t n, size_t size);
/* n bytes aligned to align (a power of two, at most 256) from QR_MALLOC,
   or NULL. Free with qrU_aligned_free, which takes NULL. */
void *qrU_aligned_alloc(size_t align, size_t n);
void qrU_aligned_free(void *p);

/* The online CPUs, 1 .. 64. */
int qrU_cpus(void);

/* fn(ud, a, b) over [0, n) cut into nthreads consecutive parts of near
   equal size, each on a thread of its own (the first on the caller's; a
   part whose thread cannot start runs there too), all done on return.
   nthreads is taken as 1 below 1 and as 64 above it, and as 1 where n is
   below 16384. For loops whose iterations are independent, so that the
   result is the same for any nthreads. */
void qrU_parallel(int nthreads, size_t n, void (*fn)(void *ud, size_t a, size_t b),
                  void *ud);
/* fn(ud, i) for every i < n, for costly independent items (a triangle's
   texture means): item i on part i mod nthreads, so that a run of costly
   items is shared out, and for any n. The same results for any nthreads. */
void qrU_parallel_each(int nthreads, size_t n, void (*fn)(void *ud, size_t i), void *ud);

/* The calling thread's numbers in the "C" locale until the matching
   qrU_locale_end, whatever the host set with setlocale: a decimal point,
   never a comma, when parsing and printing. Thread-local (POSIX uselocale):
   other threads of the host keep theirs. */
typedef struct qrU_Locale {
    void *c, *old;   /* locale_t, kept opaque so that no file needs locale.h */
} qrU_Locale;
void qrU_locale_begin(qrU_Locale *l);
void qrU_locale_end(qrU_Locale *l);

/* Reads the whole file at path into a buffer from QR_MALLOC: 0, *data and
   *len; else an errno value (EISDIR for a folder), QR_READ_NOTREG when
   regular_only and path is not a regular file, or, with max_line > 0,
   QR_READ_LONGLINE as soon as a line is longer, so that /dev/zero stops
   after max_line bytes (not for gzip data, which starts 1f 8b: its lines
   are checked once inflated, qrZ_read_text); with magic, QR_READ_NOTMAGIC
   as soon as the bytes read do not begin with it (nor with gzip's), so
   that an endless device stops within its first bytes. Never blocks on
   open: a FIFO without a writer reads as empty. data NULL: only whether
   it opens. */
int qrU_read(const char *path, int regular_only, size_t max_line, const char *magic,
             char **data, size_t *len);
/* qrU_read, and *gz 1 if the bytes are gzip data (RFC 1952), known by
   their magic: left as they are, for qrZ_gunzip_to. A file whose name ends
   in .gz but is not gzip data is QR_READ_GZIP, with *reason saying so. */
int qrZ_read(const char *path, int regular_only, size_t max_line, const char *magic,
             char **buf, size_t *n, int *gz, const char **reason);
/* qrU_read, and if the bytes are gzip data (RFC 1952), inflated in their
   place (at most QR_MAX_UNZIPPED bytes) and their lines then held to
   max_line, and the magic checked on what they inflate to. QR_READ_GZIP
   with the reason in *reason (if not NULL) for bad gzip data. */
int qrZ_read_text(const char *path, int regular_only, size_t max_line, const char *magic,
                  char **buf, size_t *n, const char **reason);
/* What a qrU_read or qr_ReadFn answer means, for a message. */
const char *qrU_read_error(int e);

/* Atomic output (util.c): a regular file is written to a temporary file
   beside it and renamed into place on success; "-", a symlink, a device or
   a pipe is written through, in place. Numbers are written in the "C"
   locale between open and close. */
typedef struct qrU_Out {
    FILE *f;
    char *path;         /* as given, for messages */
    char *tmp;          /* the temporary file; NULL if written in place */
    qrU_Locale locale;
} qrU_Out;
/* QR_OK and o->f open, or QR_EIO / QR_ENOMEM with the message. */
int qrU_out_open(qrU_Out *o, const char *path, qr_Error *err);
/* Closes and commits; QR_EIO if any write, the close or the rename failed
   (the temporary file is then removed, the target left as it was). */
int qrU_out_close(qrU_Out *o, qr_Error *err);
/* Closes without committing: the temporary file is removed (a file
   written in place keeps what was written). */
void qrU_out_abort(qrU_Out *o);

/* ---- inflate.c: gzip files ------------------------------------------------ */

/* The CRC-32 of RFC 1952 of n bytes, continuing crc (0 to start). */
uint32_t qrZ_crc32(uint32_t crc, const unsigned char *p, size_t n);
/* Every member of the gzip data in[0 .. n) (RFC 1952), inflated (RFC
   1951) into one new QR_MALLOC'd buffer of at most max bytes, each
   member's CRC-32 and size checked: QR_OK, *out and *len; or QR_EINPUT
   (corrupt, cut short, too large) or QR_ENOMEM, with the reason in *why. */
int qrZ_gunzip(const unsigned char *in, size_t n, size_t max, unsigned char **out,
               size_t *len, const char **why);
/* The same, streamed: the inflated bytes handed to sink in order, in
   pieces of up to about a megabyte, as they are made (memory: the window
   and one piece, whatever the data's size fields say), at most max in all.
   QR_OK; QR_EINPUT or QR_ENOMEM with the reason in *why (what sink was
   given before is valid data); or QRZ_STOPPED once sink returned non-zero. */
enum { QRZ_STOPPED = 1 };
int qrZ_gunzip_to(const unsigned char *in, size_t n, size_t max,
                  int (*sink)(void *ud, const unsigned char *p, size_t n), void *ud,
                  const char **why);
/* The same, inflated on a thread of its own while sink runs on the
   caller's (three pieces between them, a few megabytes); where there is
   one CPU or no thread to be had, qrZ_gunzip_to. The same pieces in the
   same order, the same answer. */
int qrZ_gunzip_piped(const unsigned char *in, size_t n, size_t max,
                     int (*sink)(void *ud, const unsigned char *p, size_t n), void *ud,
                     const char **why);
/* The Adler-32 of RFC 1950 of n bytes, continuing adler (1 to start). */
uint32_t qrZ_adler32(uint32_t adler, const unsigned char *p, size_t n);
/* One zlib stream in[0 .. n) (RFC 1950, as a PNG's IDAT data), inflated as
   qrZ_gunzip does a member, its Adler-32 checked; nothing may follow it. */
int qrZ_zlib(const unsigned char *in, size_t n, size_t max, unsigned char **out,
             size_t *len, const char **why);

/* ---- halton.c: the walk's sequences -------------------------------------- */

#define QRH_DIGITS 53  /* K <= 53, reached in base 2 */
#define QRH_LOW 6      /* bases 2 .. 13 step their lowest m digits as one */

/* The first ndims primes and, per base b, its digit count K (the largest
   with b^K <= 2^53) and the place values pw[k] = b^(K-1-k). For the first
   nlow bases (b^2 <= 256), the m lowest digits are one number s below
   G = b^m <= 256, and low[d][s] is their part of the reversed integer. */
typedef struct qrH_Table {
    int ndims;
    uint32_t *base;
    int *K;
    double *bK;              /* b^K, exact in a double */
    uint64_t *pw;            /* ndims rows of QRH_DIGITS */
    uint16_t **perm;         /* per dimension a digit permutation, or NULL */
    int nlow;                /* min(ndims, QRH_LOW) */
    int m[QRH_LOW];
    uint32_t G[QRH_LOW];
    uint64_t (*low)[256];    /* nlow rows */
    uint64_t first;          /* path i takes the vector of index i + first */
    int owen;                /* Owen's nested scramble instead of perm */
    uint64_t key;            /* its hash key, from the seed */
} qrH_Table;

/* The Halton vector of one index, stepped to the next in O(1) amortized.
   r[d] / bK[d] is phi_base[d](index), digits in dig[d * QRH_DIGITS]
   (for d < nlow: dig[0] is s, the m lowest digits together, then digits
   m .. K-1 in their places). */
typedef struct qrH_Vector {
    const qrH_Table *t;
    int ndims, capacity;     /* dimensions stepped, allocated */
    uint64_t index;
    uint64_t *r;
    uint16_t *dig;
} qrH_Vector;

/* The table of ndims dimensions (1 .. QR_MAX_DIMS) for seq, whose digit
   permutations (halton-scrambled) come from seed. QR_OK or QR_ENOMEM (no
   message: the caller names the scene); qrH_table_free releases it. */
int qrH_table_init(qrH_Table *t, int ndims, qr_Sequence seq, uint64_t seed);
void qrH_table_free(qrH_Table *t);
/* A vector of up to ndims dimensions of t, at index 0 until a seek. QR_OK
   or QR_ENOMEM; qrH_free releases it (and takes a zeroed vector). */
int qrH_init(qrH_Vector *h, const qrH_Table *t, int ndims);
void qrH_free(qrH_Vector *h);
/* Moves to index, from its digits; steps the first ndims dimensions. */
void qrH_seek(qrH_Vector *h, uint64_t index, int ndims);
/* Moves to index + 1 and writes its h->ndims values to v. */
void qrH_step(qrH_Vector *h, double *v);
double qrH_value(const qrH_Vector *h, int d);
void qrH_values(const qrH_Vector *h, double *v);  /* all h->ndims */
/* Dimension d of the vector of index, from its digits: the reference. */
double qrH_direct(const qrH_Table *t, int d, uint64_t index);

/* A number in [0, 1) from a hash of (key, index, d), 53 bits: the walk's
   numbers past the table's dimensions (walk.c). */
double qrH_hashed(uint64_t key, uint64_t index, int d);

/* The drand48 generator (ALGORITHM.md section 6): the 48-bit LCG
   x' = (a x + c) mod 2^48. seed as srand48 does it; skip n outputs in
   O(log n); next: the following output in [0, 1), as drand48. */
uint64_t qrH_lcg_seed(uint64_t seed);
uint64_t qrH_lcg_skip(uint64_t x, uint64_t n);
double qrH_lcg_next(uint64_t *x);

/* ---- bvh.c: the ray caster ------------------------------------------------ */

/* An 8-wide node: the boxes of its eight lanes, rows lo x, y, z, hi x, y, z
   (floats rounded outward), and what each lane holds (bvh.c). */
#define QRB_WIDTH 8
typedef struct qrB_Node {
    float b[6][QRB_WIDTH];
    int32_t child[QRB_WIDTH];
    int32_t pad[8];  /* 256 bytes, aligned: four whole cache lines */
} qrB_Node;

/* Four triangles of a leaf in single precision, for the conservative
   pre-test that decides which ones get the exact test in double precision
   (bvh.c). Rows: corner a x, y, z, corner b x, y, z, corner c x, y, z,
   each relative to the block's anchor, so that small triangles far from
   the scene's origin keep their shape in floats. */
typedef struct qrB_Tri4 {
    float p[9][4];
    int32_t id[4];     /* the scene's triangle index; -1: an unused lane */
    double anchor[3];  /* a point near the four triangles, a float's value
                          (kept in doubles for the origin's difference) */
    float reach;       /* at least every |coordinate| in p */
    float pad;         /* 192 bytes: three whole cache lines */
} qrB_Tri4;

/* The BVH keeps its own copy of every corner it tests, so it does not
   refer to the scene once built. The exact test reads a block's corners
   from corners[], in the order of the blocks: beside each other in memory,
   instead of through the scene's triangle and vertex arrays. */
typedef struct qrB_Bvh {
    size_t nnodes;
    qrB_Node *nodes;
    size_t nblocks;
    qrB_Tri4 *blocks;
    double (*corners)[9];  /* lane k of block j: corners[4j + k], the scene's
                              a, b, c in doubles (zeros: an unused lane) */
    double big;            /* the largest |coordinate| of a corner */
} qrB_Bvh;

typedef struct qrB_Hit {
    double t;
    double b1, b2;   /* barycentric weights of corners b and c */
    int32_t tri;     /* -1: no hit */
} qrB_Hit;

/* Builds the BVH of the scene's triangles of non-zero area (the scene's
   indices must be valid). QR_OK; QR_ENOMEM, or QR_EINPUT for more than
   2^29 - 1 triangles, with a message. qrB_free releases it (and takes a
   zeroed or failed one). */
int qrB_build(qrB_Bvh *bvh, const qr_Scene *scene, qr_Error *err);
/* The same on threads threads (0: the online CPUs, 1: this one alone):
   the same BVH, byte for byte, for any count. */
int qrB_build_threads(qrB_Bvh *bvh, const qr_Scene *scene, int threads, qr_Error *err);
void qrB_free(qrB_Bvh *bvh);
size_t qrB_bytes(const qrB_Bvh *bvh);  /* nodes and triangle data */
/* The closest hit along o + t d, 0 < t < tmax, ignoring triangle skip; of
   equally close hits, the triangle of least index. 1 and *hit if there is
   one, else 0 (hit->tri = -1). */
int qrB_intersect(const qrB_Bvh *bvh, const double o[3], const double d[3],
                  double tmax, int32_t skip, qrB_Hit *hit);
/* The same for tmin < t < tmax: past a hit at tmin. */
int qrB_intersect_after(const qrB_Bvh *bvh, const double o[3],
                        const double d[3], double tmin, double tmax,
                        int32_t skip, qrB_Hit *hit);
/* The same, by testing every triangle: the reference for the tests. */
int qrB_intersect_brute(const qrB_Bvh *bvh, const double o[3],
                        const double d[3], double tmax, int32_t skip,
                        qrB_Hit *hit);

#ifdef QRB_COUNT
/* What the traversal did, counted on each thread when bvh.c is built with
   -DQRB_COUNT (the bench's counting build only: the counts cost time). */
typedef struct qrB_Counts {
    uint64_t rays, nodes, blocks, exact;  /* casts, wide nodes visited, blocks
                                             of four pre-tested, triangles
                                             given the exact test */
} qrB_Counts;
extern _Thread_local qrB_Counts qrB_counts;
#endif

/* ---- png.c: PNG images ---------------------------------------------------- */

/* A PNG's pixels as stored: channels samples a pixel (1 grey, 2 grey and
   alpha, 3 RGB, 4 RGBA; a palette image is given as RGB), each 0 ..
   maxval (2^depth - 1; 255 for a palette), rows top-down. */
typedef struct qrN_Png {
    int width, height, channels;
    unsigned maxval;
    uint16_t *v;
} qrN_Png;
/* Decodes the PNG file data[0 .. len): QR_OK and *img; or QR_EINPUT (not
   a PNG, corrupt, cut short, larger than QR_MAX_IMAGE or QR_MAX_TEXELS)
   or QR_ENOMEM, with the reason in *why and *img empty. qrN_free releases
   it (and takes an empty one). */
int qrN_decode(const unsigned char *data, size_t len, qrN_Png *img,
               const char **why);
void qrN_free(qrN_Png *img);

/* ---- jpeg.c: JPEG images ------------------------------------------------- */

/* A JPEG's pixels: channels (1 grey, 3 RGB) 8-bit samples a pixel, rows
   top-down, as libjpeg's djpeg writes them. */
typedef struct qrJ_Image {
    int width, height, channels;
    unsigned char *v;
} qrJ_Image;
/* Decodes the JPEG file data[0 .. len) (jpeg.c's top comment says which):
   QR_OK and *img; or QR_EINPUT (not a JPEG, a kind not read, corrupt, cut
   short, too large) or QR_ENOMEM, with the reason in *why and *img empty.
   qrJ_free releases it (and takes an empty one). */
int qrJ_decode(const unsigned char *data, size_t len, qrJ_Image *img, const char **why);
void qrJ_free(qrJ_Image *img);

/* ---- ppm.c: image files ---------------------------------------------------- */

/* The 8-bit sRGB code of a linear value (IEC 61966-2-1), clamped. */
unsigned char qrP_srgb8(double linear);

/* A PNM or PFM file's samples (P2, P5 grey and P3, P6 RGB of maxval 1 ..
   65535, binary ones of two bytes big-endian past 255; Pf grey and PF RGB
   floats), rows top-down: PNM samples as their codes (0 .. maxval), PFM
   ones as stored (maxval 1). */
typedef struct qrP_Pnm {
    int width, height, channels, is_float;
    unsigned maxval;
    float *v;
} qrP_Pnm;
/* QR_OK and *img; QR_EINPUT (not such a file, a bad header, a size past
   QR_MAX_IMAGE or QR_MAX_TEXELS, too few or too many samples) or
   QR_ENOMEM with the reason in *why. qrP_pnm_free releases it. */
int qrP_pnm_parse(const unsigned char *data, size_t len, qrP_Pnm *img,
                  const char **why);
void qrP_pnm_free(qrP_Pnm *img);
/* A TGA file's pixels (ppm.c says which): channels 8-bit samples a pixel
   (1 grey, 3 RGB), rows top-down. QR_OK; or QR_EINPUT (not a TGA, a kind
   not read, cut short, too large) or QR_ENOMEM, with the reason in *why.
   qrP_tga_free releases it. */
typedef struct qrP_Tga {
    int width, height, channels;
    unsigned char *v;
} qrP_Tga;
int qrP_tga_parse(const unsigned char *data, size_t len, qrP_Tga *img, const char **why);
void qrP_tga_free(qrP_Tga *img);

/* ---- elements.c: a triangle cut into elements ------------------------------- */

/* K, the cuts per side of triangle t, so that it has K^2 elements:
   subdiv, or with max_edge > 0 the least K >= 1 whose element edges are
   all at most max_edge (a double: it may exceed every limit). */
double qrE_cuts(const qr_Scene *s, const qr_Triangle *t, int subdiv,
                double max_edge);
/* The element of a triangle cut K x K that holds barycentric (b1, b2), in
   the grid's order (elements.c). Inline here: the walk calls it at every
   hit, and a call would make it spill its doubles around it. */
static inline size_t qrE_local(uint32_t K, double b1, double b2)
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
/* The corners of element local of triangle t cut K x K, counter-clockwise
   as the triangle's. */
void qrE_corners(const qr_Scene *s, int32_t t, uint32_t K, size_t local,
                 double p[3][3]);
/* The same corners as barycentric weights (b1, b2) of corners b and c. */
void qrE_bary(uint32_t K, size_t local, double b[3][2]);

/* ---- texture.c: texture images and their lookups ------------------------------ */

/* The most cells between texel centres qrT_mean integrates one triangle
   on; beyond them it integrates on the coarsest pyramid level that fits. */
#define QRT_MEAN_CELLS (1 << 20)

/* Decodes a PNG, PNM or PFM file into *t (linear RGB, its pyramid; t->file
   left for the caller): QR_OK; QR_EINPUT or QR_ENOMEM with the reason in
   *why and *t empty. qrT_free releases it (and takes an empty one). */
int qrT_decode(qr_Texture *t, const unsigned char *data, size_t len,
               const char **why);
void qrT_free(qr_Texture *t);
/* The map's value at texture coordinates (u, v), bilinear on level 0. */
void qrT_sample(const qr_Texture *t, const qr_TexMap *m, double u, double v,
                double out[3]);
/* The same for a footprint of texels level-0 texels across: trilinear
   between the two levels about log2(texels). */
void qrT_sample_lod(const qr_Texture *t, const qr_TexMap *m, double u,
                    double v, double texels, double out[3]);
/* The mean of the map's value over the uv triangle: exact, up to
   rounding, for triangles of up to QRT_MEAN_CELLS texel cells (texture.c);
   larger ones on a pyramid level. */
void qrT_mean(const qr_Texture *t, const qr_TexMap *m, const double uv[3][2],
              double out[3]);
/* The least and greatest texel of level 0, per channel (NaN: lo NaN). */
void qrT_range(const qr_Texture *t, double lo[3], double hi[3]);
/* The texture map m puts on triangle t of s, and t's corners' (u, v) in
   uv; NULL if m has no texture or t no texture coordinates (then the
   plain value holds on t). */
const qr_Texture *qrT_map(const qr_Scene *s, size_t t, const qr_TexMap *m,
                          double uv[3][2]);
/* (u, v) at barycentric (b1, b2) of the uv triangle. */
void qrT_at(const double uv[3][2], double b1, double b2, double out[2]);
/* plain times the mean of m over element local of triangle t cut K x K
   (qrE_bary), or plain where qrT_map gives NULL. */
void qrT_element_mean(const qr_Scene *s, size_t t, const qr_TexMap *m,
                      const double plain[3], uint32_t K, size_t local,
                      double out[3]);

/* ---- outside.c: light from outside the scene ------------------------------ */

/* The sky or the sun as an emitter of the walk (outside.c's top comment):
   its particles start on a disk of radius disk about centre + radius w,
   perpendicular to w (the sky: w the particle's own direction back to the
   sky; the sun: w = axis), and its power is Phi_c = gain colour_c. */
enum { QRO_MAX = 2 };
typedef struct qrO_Light {
    int sun;                 /* 0: the sky, 1: the sun */
    double colour[3];        /* the sky's radiance; the sun's irradiance */
    double axis[3];          /* unit: the sky's pole; toward the sun */
    double centre[3];        /* the scene's bounding sphere, a little */
    double radius;           /* larger (its start points are off the scene) */
    double disk;             /* the start disk's radius */
    double sin2;             /* the sun: sin^2 of its angular radius */
    double gain;             /* the sky 2 pi^2 R^2, the sun pi disk^2 */
} qrO_Light;

/* o's numbers as qr_Outside says they must be: QR_OK, or QR_EINPUT and
   what is wrong. */
int qrO_check(const qr_Outside *o, qr_Error *err);
/* 1 if o has a sky or a sun. */
int qrO_any(const qr_Outside *o);
/* The sky's pole as a unit vector: o->sky_up, or +y where that is 0 (or
   no direction). */
void qrO_sky_up(const qr_Outside *o, double up[3]);
/* The lights of a checked o, the sky first, for a scene inside the box
   lo .. hi: into l (room for QRO_MAX), and their count. */
size_t qrO_lights(const qr_Outside *o, const double lo[3], const double hi[3],
                  qrO_Light *l);

/* ---- scene.c: what a valid scene is --------------------------------------- */

/* The loader's rules for one value, shared with qr_scene_new and qr_solve
   so that a scene from arrays is held to the same ones: 0 if x obeys, else
   -1 and why in msg ("Kd 1.5 is outside [0,1] (a reflectance)"). */
int qrS_check_coord(double x, char *msg, size_t cap);
int qrS_check_kd(const double kd[3], char *msg, size_t cap);
int qrS_check_ks(const double ks[3], char *msg, size_t cap);
int qrS_check_ke(const double ke[3], char *msg, size_t cap);
/* A texture's texels as a map_Kd (emitter 0: in [0,1]) or map_Ke
   (emitter 1: finite, >= 0) must be: 0, or -1 and why. */
int qrS_check_texture(const qr_Texture *t, int emitter, char *msg, size_t cap);
/* How material m reflects specularly ([Kel96] 3.2, docs/FORMATS.md, "Specular surfaces"):
   QRS_DIFFUSE (no Ks, or illum 0 or 1), QRS_MIRROR (illum 3, 5) or
   QRS_GLOSSY (a normalized Phong lobe of exponent Ns); *lobe_max the most
   the lobe's sampling weight (n + 2) / (n + 1) cos can be (1 for a
   mirror), and *scale the factor that brings lobe_max max Ks + max Kd down
   to 1 (1 if it is not above), which the walk applies to Kd and Ks. */
enum { QRS_DIFFUSE = 0, QRS_MIRROR = 1, QRS_GLOSSY = 2 };
int qrS_specular(const qr_Material *m, double *lobe_max, double *scale);
/* A new material named name with the defaults of an MTL newmtl. */
void qrS_material_init(qr_Material *m, const char *name);
/* Every rule of a loaded scene: counts within the limits, vertices finite
   and within QR_MAX_COORD, indices in range, materials valid. QR_OK or
   QR_EINPUT with "name: what is wrong". */
int qrS_validate(const qr_Scene *s, qr_Error *err);
/* The box lo .. hi of the corners of the scene's triangles (lo +inf, hi
   -inf without any). */
void qrS_bounds(const qr_Scene *s, double lo[3], double hi[3]);
/* One pass over the triangles: *ndegenerate, the count of zero area; and
   the return, the count of those of non-zero area that coincide exactly
   with an earlier one (the same three corner positions, in any order),
   one such pair in ex (or -1, -1); -1: out of memory. O(n), by hashing. */
long qrS_survey(const qr_Scene *s, size_t *ndegenerate, int32_t ex[2]);

/* ---- raster.c: the rasterizer ---------------------------------------------- */

/* A camera prepared for projecting: an orthonormal frame (r right, u up,
   f forward), pixels per unit of x/z, and the clip slopes of the guard
   band around the view. */
typedef struct qrR_View {
    double eye[3], r[3], u[3], f[3];
    double scale, kx, ky, znear;
    int width, height;
} qrR_View;

/* A frame being drawn: linear colour, 1/z (0: empty) and, if asked for,
   the number of fragments each pixel received (before the depth test). */
typedef struct qrR_Raster {
    int width, height;
    float *rgb;
    double *depth;
    uint32_t *count;
} qrR_Raster;

/* img's pixels (width and height set, rgb allocated) from the aa x aa
   samples of each in r: their mean, with opt->display and aa > 1 of the
   samples clamped at the exposure's white first (img->stops, display). */
void qrR_resolve(const qrR_Raster *r, int aa, const qr_RenderOptions *opt, qr_Image *img);
/* 0, or -1 for a degenerate camera (eye = at, up along the view, fov
   outside (0, 180)). */
int qrR_view_init(qrR_View *v, const qr_Camera *cam, double znear);
/* 0 or -1 (out of memory); qrR_free releases it. count: keep counts. */
int qrR_init(qrR_Raster *r, int width, int height, int count);
void qrR_free(qrR_Raster *r);
/* Draws the triangle p with corner colours col, both sides, z-tested. */
void qrR_triangle(qrR_Raster *r, const qrR_View *v, const double p[3][3],
                  const float col[3][3]);
/* What a textured element is drawn with (raster.c, shade): its corners'
   texture coordinates, the maps on Kd and Ke (a NULL texture: the plain
   value alone), the plain values. */
typedef struct qrR_Shade {
    double uv[3][2];
    const qr_Texture *kd_tex, *ke_tex;
    const qr_TexMap *kd_map, *ke_map;
    double kd[3], ke[3];
} qrR_Shade;
/* qrR_triangle with sh: col is the incident term B, and each pixel B
   rho(x) + Le(x) by sh's textures; sh NULL: col as it is. */
void qrR_triangle_shaded(qrR_Raster *r, const qrR_View *v, const double p[3][3],
                         const float col[3][3], const qrR_Shade *sh);
/* col[3 e + k] = the colour of corner k of element e (raster.c): value[e],
   L if value is NULL, smoothed unless flat, across elements of one
   material and, if kind is not NULL, one kind. QR_OK or QR_ENOMEM. */
int qrR_vertex_values(const qr_Solution *sol, int flat, double crease,
                      const double (*value)[3], const unsigned char *kind,
                      float (*col)[3]);
/* col[3 e + k] = the colour of corner k of element e: L, or with flat = 0
   its smoothed mean (raster.c). QR_OK or QR_ENOMEM. */
int qrR_vertex_colours(const qr_Solution *sol, int flat, double crease,
                       float (*col)[3]);

/* ---- walk.c: the scene's quantities, the scheduler, one path --------------- */

/* The inverse of a distribution function: for v in [0, 1), the least k
   with cdf[k] > v, or n - 1 if there is none; cdf rising (ties allowed).
   A guide table [CA74] of ncells >= 2 n cells, ncells a power of two,
   holds the answer for each cell's lower end. */
typedef struct qrW_Guide {
    const double *cdf;
    size_t n, ncells;
    uint32_t *cell;
} qrW_Guide;
/* QR_OK or QR_ENOMEM; QR_FREE(g->cell) releases it. */
int qrW_guide_init(qrW_Guide *g, const double *cdf, size_t n);
size_t qrW_guide_find(const qrW_Guide *g, double v);

/* *c = cos(2 pi v), *s = sin(2 pi v) for v in [0, 1], within 3e-16. */
void qrW_turn(double v, double *c, double *s);
/* A cosine-distributed direction about the unit vector n (ALGORITHM.md
   section 3): theta = asin(sqrt(u)), phi = 2 pi v. */
void qrW_cosine_dir(const double n[3], double u, double v, double d[3]);

/* What a reflection reads of the triangle it hit, together: 32 bytes,
   aligned, so one cache line and never two (three separate arrays were
   three misses a ray in the large scenes). */
typedef struct qrW_Face {
    double n[3];             /* the unit front normal */
    uint32_t first, ksub;    /* cut into ksub^2 elements, first .. */
} qrW_Face;

/* A material's specular part as the walk uses it ([Kel96] 3.2, walk.c):
   at a hit, with the probability ps the specular branch (QRS_MIRROR or
   QRS_GLOSSY of exponent n), else the diffuse one; q = lobe_max max Ks +
   max Kd <= 1 is the surface's survival rate (the absorbing walk's index
   test, the paper walk's roulette on a specular segment). */
#define QRW_LEVELS (QR_MAX_DIMS / 2 - 2)  /* the paper's schedule's depths */
/* The walk's version, in every partial's scene hash: raised whenever a
   change makes other paths (a state of the old walk cannot continue). */
#define QRW_VERSION 2
#define QRW_SPEC_CAP 64   /* specular segments of one path of the paper's walk */
typedef struct qrW_Spec {
    int kind;
    double n, ps, q, max_ks, max_kd;
} qrW_Spec;

/* The scene as the walk sees it, read-only while tracing: per triangle its
   area, unit front normal and elements; per material rho / rho_bar; the
   emitters' cumulative distribution; the scheduler's ranges. */
typedef struct qrW_Walk {
    const qr_Scene *scene;
    const qr_Options *opt;
    qrB_Bvh bvh;
    double *area;
    qrW_Face *face;
    size_t nelements;
    double (*atten)[3];      /* per material: rho / q, the power's factor */
    double *surv;            /* per material: q, the survival rate (paper:
                                rho_bar everywhere, so atten is (3.3)) */
    unsigned char *textured; /* per material: 1 if its Kd has a texture */
    double (*tex_hi)[3];     /* per texture its greatest texel (walk.c) */
    qrW_Spec *spec;          /* per material its specular part, or NULL
                                (none, or --no-specular) */
    qr_Scene scaled;         /* the scene with the Kd and Ks the walk uses,
                                when a material had to be scaled (walk.c) */
    double (*el_rho)[3];     /* per element the mean rho and Le over it, */
    double (*el_le)[3];      /* if any triangle is textured (else NULL) */
    int absorb;              /* the absorbing walk, else the paper's */
    double growth;           /* max q (rho / q)^2 (qr_Solution.growth) */
    double rho_bar;
    size_t nemit;            /* emitters: nfaces faces, then the outside */
    size_t nfaces;           /* lights (emit -1), outside[k - nfaces] */
    qrO_Light outside[QRO_MAX];
    size_t noutside;
    int32_t *emit;           /* triangle of emitter k */
    double *cdf;             /* P(k) = sum_{m<=k} p_m, cdf[nemit-1] = 1 */
    qrW_Guide guide;         /* the emitter of v0, by the cdf */
    double (*w0)[3];         /* P_k / p_k, N times the starting power */
    double (*ele)[3];        /* emitter k's mean Le (in units of 2^ke_exp) */
    unsigned char *etex;     /* 1 if emitter k's Le has a texture on it */
    double (*eframe)[2][3];  /* the frame (t, b) about emitter k's normal */
    double unit, inv_unit;   /* fixed-point quantum of the power sums, 2^e, */
    int ke_exp;              /* in units of 2^ke_exp (walk.c, ke_scaled) */
    qr_Range ranges[QR_MAX_DIMS / 2];  /* paper: the schedule; absorb: the
                                plan of how many dimensions to step */
    int nranges;
    uint64_t untraced;
    int dims;                /* Halton dimensions: path 0's (paper), the
                                plan's deepest (absorb; further dimensions
                                are hashed, walk.c) */
    double build_seconds;    /* the BVH */
    double coplanar_t;       /* hits nearer may lie in the ray's own plane, */
    double coplanar_d;       /* which is a plane this near (walk.c) */
    qrH_Table halton;
} qrW_Walk;

/* What one worker has deposited. Powers are sums of integers in units of
   Walk.unit, so they do not depend on the order of the additions: any
   number of threads, any split of the paths, gives the same bits. */
typedef struct qrW_Tally {
    qr_Sum (*phi)[3];        /* per element */
    qr_Sum escaped[3];
    qr_Sum truncated[3];     /* rho w of the paths ended without a stand-in */
    qr_Sum (*level)[3];      /* the paper's walk: rho w at each depth l <
                                QRW_LEVELS; NULL in the absorbing walk */
    uint64_t rays;
    int deepest;             /* the most reflections of a path traced */
    int keep;                /* 1: keep the stops (qr_Options.keep_stops) */
    int nomem;               /* 1: a stop could not be kept */
    int zero;                /* 1: every sum is 0 (after init, clear or a
                                move out of it; a path traced into it or a
                                take clears it); a move into it swaps the
                                arrays */
    qr_Stop *stops;          /* where paths stopped because of N, */
    size_t nstops, cap;      /* in the order traced */
} qrW_Tally;

/* A zeroed tally for w's paths: 0, or -1 (out of memory; free it still).
   qrW_tally_free takes a zeroed or failed one too. */
int qrW_tally_init(const qrW_Walk *w, qrW_Tally *t);
void qrW_tally_free(qrW_Tally *t);
/* Zeroes t's sums and counts. */
void qrW_tally_clear(const qrW_Walk *w, qrW_Tally *t);
/* Adds from into to, and zeroes from. */
void qrW_tally_move(const qrW_Walk *w, qrW_Tally *to, qrW_Tally *from);
/* Appends n stops to t's (out of memory: t->nomem set). */
void qrW_tally_keep(qrW_Tally *t, const qr_Stop *stops, size_t n);
/* Takes from's sums and rays out of to (exact: integers). */
void qrW_tally_take(const qrW_Walk *w, qrW_Tally *to, const qrW_Tally *from);

/* Everything the paths need, for a valid scene and checked options: the
   areas, normals and elements, rho_bar, the emitters, the BVH, the
   schedule, the fixed-point unit and the Halton table. QR_OK, or
   QR_EINPUT / QR_ENOMEM with a message; qrW_free releases it (on failure
   it is released already). */
int qrW_init(qrW_Walk *w, const qr_Scene *s, const qr_Options *opt,
             qr_Error *err);
void qrW_free(qrW_Walk *w);
/* Who hears a traced path's steps (qr_trace_path). */
typedef struct qrW_Recorder {
    qr_PathFn fn;
    void *ud;
    int ncoords;             /* the numbers the path uses; 0: 2j + 4;
                                -1: not told (START has none), so the
                                absorbing walk traces the path once */
} qrW_Recorder;
/* The walk's ray origin on triangle tri at barycentric (b1, b2), moved
   1e-7 of the way to its centroid (walk.c, ray_origin), for the final pass. */
void qrW_ray_origin(const qr_Scene *s, int32_t tri, double b1, double b2, double x[3]);
/* Whether a point x near triangle b (unit normal nb, corner p) lies in the
   plane of a triangle of unit normal na: parallel within 1e-9 and x
   within coplanar_d of b's plane (walk.c, in_plane_of: a hit there is
   rounding, looked past). */
int qrW_in_plane(const double na[3], const double nb[3], const double p[3],
                 const double x[3], double coplanar_d);
/* The specular direction at a hit (walk.c): the mirror image r of the
   unit direction d about the unit normal n (on the side d came from), or
   for a glossy lobe a direction about r of density (n + 1) / (2 pi)
   cos^n alpha [LW94], from (u1, u2) in [0,1)^2. Returns the cosine of the
   new direction with n (<= 0: below the surface, absorbed). The sample's
   weight is Ks times 1 (mirror) or (n + 2) / (n + 1) times that cosine. */
double qrW_specular_dir(const qrW_Spec *sp, const double d[3],
                        const double n[3], double u1, double u2, double out[3]);
/* The reflections j of the range of ranges[0 .. n-1] (a schedule's or a
   plan's: ranges[k] = [begin, end), begin falling as k grows) that holds
   path i; -1 if none does (the paper's untraced lowest paths). */
int qrW_range_of(const qr_Range *ranges, int n, uint64_t i);
/* Continues the path that stopped at st (qr_Stop) at w's N, into t: its
   reflections, or -1 if w's schedule never traces the path (the paper's
   lowest paths: the caller's to take out). At the same N it stops at st
   again, and t keeps st as it was. */
int qrW_trace_stop(const qrW_Walk *w, qrW_Tally *t, const qr_Stop *st);
/* The doubles qrW_trace_one's v must hold: every number a path can use. */
int qrW_numbers_max(const qrW_Walk *w);
/* Traces path i alone into t, telling rec of every step: its reflections,
   or -1 if the scheduler never traces it. scratch is a second tally to
   trace into first (the absorbing walk learns how many numbers the path
   uses before it tells of them); h as for qrW_trace_range, v of
   qrW_numbers_max doubles. */
int qrW_trace_one(const qrW_Walk *w, qrW_Tally *t, qrW_Tally *scratch,
                  qrH_Vector *h, double *v, uint64_t i,
                  const qrW_Recorder *rec);
/* Traces paths begin .. end-1, all of one range of w->ranges, whose j is
   given, into t; h (of w->dims dimensions) and v (as many doubles) are the
   caller's scratch. */
void qrW_trace_range(const qrW_Walk *w, qrW_Tally *t, qrH_Vector *h,
                     double *v, uint64_t begin, uint64_t end, int j);

#endif /* QR_INTERNAL_H */
