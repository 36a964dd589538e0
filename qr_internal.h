/* qr_internal.h - declarations shared between qmcrad's own files only.

   Modules: halton.c (the Halton sequence), bvh.c (the ray caster), obj.c
   (the OBJ/MTL loader), qmcrad.c (the walk and its results). Nothing here
   is part of the public API in qmcrad.h. */
#ifndef QR_INTERNAL_H
#define QR_INTERNAL_H

#include <stdio.h>
#include "qmcrad.h"

/* Built with -DQR_TEST_ALLOC, every allocation of the library goes through
   hooks that a test can make fail at the n-th call (tests/alloc.c). Every
   .c file includes <stdlib.h> before this header. */
#ifdef QR_TEST_ALLOC
#include <stdlib.h>
void *qr_test_malloc(size_t n);
void *qr_test_calloc(size_t n, size_t size);
void *qr_test_realloc(void *p, size_t n);
void *qr_test_aligned_alloc(size_t align, size_t n);
#define malloc(n) qr_test_malloc(n)
#define calloc(n, s) qr_test_calloc(n, s)
#define realloc(p, n) qr_test_realloc(p, n)
#define aligned_alloc(a, n) qr_test_aligned_alloc(a, n)
#endif

/* A broken invariant is a bug in qmcrad, not a user mistake. */
#include <assert.h>
#define QR_ASSERT(c) assert(c)

int qr_error(qr_Error *err, int code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* ---- halton.c ---------------------------------------------------------- */

#define QR_HALTON_DIGITS 53  /* K <= 53, reached in base 2 */
#define QR_HALTON_LOW 6      /* bases 2 .. 13 step their lowest m digits as one */

/* The first ndims primes and, per base b, its digit count K (the largest
   with b^K <= 2^53) and the place values pw[k] = b^(K-1-k). For the first
   nlow bases (b^2 <= 256), the m lowest digits are one number s below
   G = b^m <= 256, and low[d][s] is their part of the reversed integer. */
typedef struct qr_HaltonTable {
    int ndims;
    uint32_t *base;
    int *K;
    double *bK;              /* b^K, exact in a double */
    uint64_t *pw;            /* ndims rows of QR_HALTON_DIGITS */
    uint16_t **perm;         /* per dimension a digit permutation, or NULL */
    int nlow;                /* min(ndims, QR_HALTON_LOW) */
    int m[QR_HALTON_LOW];
    uint32_t G[QR_HALTON_LOW];
    uint64_t (*low)[256];    /* nlow rows */
} qr_HaltonTable;

/* The Halton vector of one index, stepped to the next in O(1) amortized.
   r[d] / bK[d] is phi_base[d](index), digits in dig[d * QR_HALTON_DIGITS]
   (for d < nlow: dig[0] is s, the m lowest digits together, then digits
   m .. K-1 in their places). */
typedef struct qr_Halton {
    const qr_HaltonTable *t;
    int ndims, capacity;     /* dimensions stepped, allocated */
    uint64_t index;
    uint64_t *r;
    uint16_t *dig;
} qr_Halton;

int qr_halton_table_init(qr_HaltonTable *t, int ndims, qr_Sequence seq,
                         uint64_t seed);
void qr_halton_table_free(qr_HaltonTable *t);
int qr_halton_init(qr_Halton *h, const qr_HaltonTable *t, int ndims);
void qr_halton_free(qr_Halton *h);
void qr_halton_seek(qr_Halton *h, uint64_t index, int ndims);
void qr_halton_step(qr_Halton *h, double *v);  /* to index + 1; its values */
double qr_halton_value(const qr_Halton *h, int d);
void qr_halton_values(const qr_Halton *h, double *v);  /* all h->ndims */
double qr_halton_direct(const qr_HaltonTable *t, int d, uint64_t index);

/* ---- bvh.c ------------------------------------------------------------- */

/* An 8-wide node: the boxes of its eight lanes, rows lo x, y, z, hi x, y, z
   (floats rounded outward), and what each lane holds (bvh.c). */
#define QR_BVH_WIDTH 8
typedef struct qr_BvhNode {
    float b[6][QR_BVH_WIDTH];
    int32_t child[QR_BVH_WIDTH];
    int32_t pad[8];  /* 256 bytes, aligned: four whole cache lines */
} qr_BvhNode;

/* Four triangles of a leaf in single precision, for the conservative
   pre-test that decides which ones get the exact test in double precision
   (bvh.c). Rows: corner a x, y, z, corner b x, y, z, corner c x, y, z,
   each relative to the block's anchor, so that small triangles far from
   the scene's origin keep their shape in floats. */
typedef struct qr_BvhTri4 {
    float p[9][4];
    int32_t id[4];    /* the scene's triangle index; -1: an unused lane */
    float anchor[3];  /* a point near the four triangles */
    float reach;      /* at least every |coordinate| in p */
    float pad[4];     /* 192 bytes: three whole cache lines */
} qr_BvhTri4;

/* The BVH refers to the scene's vertices and triangles, which must outlive
   it: the exact test reads the corners from there. */
typedef struct qr_Bvh {
    size_t nnodes;
    qr_BvhNode *nodes;
    size_t nblocks;
    qr_BvhTri4 *blocks;
    double big;                   /* the largest |coordinate| of a corner */
    const double (*vertices)[3];  /* the scene's */
    const qr_Triangle *triangles;
} qr_Bvh;

typedef struct qr_Hit {
    double t;
    double b1, b2;   /* barycentric weights of corners b and c */
    int32_t tri;     /* -1: no hit */
} qr_Hit;

int qr_bvh_build(qr_Bvh *bvh, const qr_Scene *scene, qr_Error *err);
void qr_bvh_free(qr_Bvh *bvh);
size_t qr_bvh_bytes(const qr_Bvh *bvh);  /* nodes and triangle data */
/* The closest hit along o + t d, 0 < t < tmax, ignoring triangle skip; of
   equally close hits, the triangle of least index. */
int qr_bvh_intersect(const qr_Bvh *bvh, const double o[3], const double d[3],
                     double tmax, int32_t skip, qr_Hit *hit);
/* The same, by testing every triangle: the reference for the tests. */
int qr_bvh_intersect_brute(const qr_Bvh *bvh, const double o[3],
                           const double d[3], double tmax, int32_t skip,
                           qr_Hit *hit);

/* ---- raster.c ---------------------------------------------------------- */

/* A camera prepared for projecting: an orthonormal frame (r right, u up,
   f forward), pixels per unit of x/z, and the clip slopes of the guard
   band around the view. */
typedef struct qr_View {
    double eye[3], r[3], u[3], f[3];
    double scale, kx, ky, znear;
    int width, height;
} qr_View;

/* A frame being drawn: linear colour, 1/z (0: empty) and, if asked for,
   the number of fragments each pixel received (before the depth test). */
typedef struct qr_Raster {
    int width, height;
    float *rgb;
    double *depth;
    uint32_t *count;
} qr_Raster;

int qr_view_init(qr_View *v, const qr_Camera *cam, double znear);
int qr_raster_init(qr_Raster *r, int width, int height, int count);
void qr_raster_free(qr_Raster *r);
void qr_raster_triangle(qr_Raster *r, const qr_View *v, const double p[3][3],
                        const float col[3][3]);
int qr_vertex_colours(const qr_Solution *sol, int flat, double crease,
                      float (*col)[3]);

/* ---- ppm.c ------------------------------------------------------------- */

/* The 8-bit sRGB code of a linear value (IEC 61966-2-1), clamped. */
unsigned char qr_srgb8(double linear);
/* qr_image_load from memory; name is for messages. */
int qr_image_parse(qr_Image **out, const char *name, const unsigned char *data,
                   size_t len, qr_Error *err);

/* ---- qmcrad.c ---------------------------------------------------------- */

/* n = the unit normal of the triangle (a, b, c), counter-clockwise front,
   or 0 if it is degenerate; returns |(b - a) x (c - a)|, twice its area. */
double qr_unit_normal(const double a[3], const double b[3], const double c[3],
                      double n[3]);
/* A cosine-distributed direction about the unit vector n (ALGORITHM.md
   section 3): theta = asin(sqrt(u)), phi = 2 pi v. */
void qr_cosine_dir(const double n[3], double u, double v, double d[3]);
/* *c = cos(2 pi v), *s = sin(2 pi v) for v in [0, 1], within 3e-16. */
void qr_turn(double v, double *c, double *s);

/* The inverse of a distribution function: for v in [0, 1), the least k
   with cdf[k] > v, or n - 1 if there is none; cdf rising (ties allowed).
   A guide table [CA74] of ncells >= 2 n cells, ncells a power of two,
   holds the answer for each cell's lower end. */
typedef struct qr_Guide {
    const double *cdf;
    size_t n, ncells;
    uint32_t *cell;
} qr_Guide;
int qr_guide_init(qr_Guide *g, const double *cdf, size_t n);  /* QR_ENOMEM */
size_t qr_guide_find(const qr_Guide *g, double v);

/* The element of a triangle cut K x K that holds barycentric (b1, b2). */
size_t qr_element_local(uint32_t K, double b1, double b2);

/* The drand48 generator [ALGORITHM.md section 6]: 48-bit LCG. */
uint64_t qr_lcg_seed(uint64_t seed);
uint64_t qr_lcg_skip(uint64_t x, uint64_t n);
double qr_lcg_next(uint64_t *x);

/* Atomic output: write to path.tmp.PID, rename on success. "-" and
   anything that is not a regular file are written directly. */
typedef struct qr_Out {
    FILE *f;
    char path[1024], tmp[1100];
    int direct;
} qr_Out;
int qr_out_open(qr_Out *o, const char *path, qr_Error *err);
int qr_out_close(qr_Out *o, qr_Error *err);  /* commits; fails on any error */
void qr_out_abort(qr_Out *o);

#endif /* QR_INTERNAL_H */
