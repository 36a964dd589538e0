/* bvh.c - the ray caster h(x, w) of (3.2): the first surface point hit by
   the ray from x in direction w.

   A bounding volume hierarchy over the scene's triangles of non-zero area.
   It is built as a binary tree, top-down, with the surface area heuristic
   over binned centroids [Wal07], then collapsed into 8-wide nodes, each
   holding its children's boxes as eight floats per coordinate, so that the
   eight boxes are tested four at a time by vector instructions (SSE2, part
   of every x86-64; plain C loops elsewhere). Children are visited nearest
   first; a box further than the hit found is not entered.

   A leaf holds its triangles in blocks of four, in floats relative to an
   anchor near them. One vector pass over a block (tri4_maybe) rules out
   the triangles the ray's line certainly misses, with a proven bound on
   its rounding; only the others get the exact test, which reads the
   scene's corners in double precision from the BVH's own copy, stored
   block by block beside each other (qrB_Bvh.corners), not through the
   scene's triangle and vertex arrays.

   Triangles are intersected in double precision with the watertight test of
   Woop, Benthin and Wald [WBW13]: the ray is sheared to run along +z, and
   each edge's 2D cross product is computed from the same two sheared
   corners by the same formula in both triangles that share the edge, so the
   two results are exact negatives and a ray through the seam hits at least
   one of them. Every hit at t > 0 counts: the walk starts its rays strictly
   inside a triangle (walk.c, ray_origin), so a coplanar neighbour is never
   met near t = 0, and a wall meeting the floor at a corner is met at t > 0.

   Box tests must never miss a box the exact test would enter. Boxes are
   rounded outward to floats and widened by a margin of 2^-19 of the
   scene's largest coordinate, which covers the rounding of the ray's origin
   and direction to floats along the whole scene (each at most 2^-24 of
   it); the far slab distance is widened by 2^-20, which covers the rounding
   of the slab arithmetic [Ize13].

   Invariants: node 0 is the root; child[k] >= 0 is an inner node, child[k]
   = LEAF(first, n) a leaf holding blocks[first .. first + n - 1], and EMPTY
   an unused lane whose box is empty (lo = +inf, hi = -inf); every box
   contains the corners of all triangles below it. */
/* pthreads: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

/* SSE2 is part of every x86-64; -DQR_PORTABLE builds the plain C loops,
   which compute the same values (the sanitizer run of the tests uses it). */
#if defined(__SSE2__) && !defined(QR_PORTABLE)
#define QR_SSE 1
#include <emmintrin.h>
#endif

#define BINS 16
#define LEAF_MAX 8         /* a larger node is always split */
#define TRAVERSAL_COST 0.5 /* SAH cost of a node visit, per block of four tested */
#define MEDIAN_DEPTH 48    /* deeper than this: split at the median */
#define PAR_MIN 4096       /* a subtree built on a thread of its own: at least */
#define FAR_WIDEN (1 + 0x1p-20f) /* far slab distances, for rounding [Ize13] */
#define WIDTH QRB_WIDTH
#define STACK (7 * 96)     /* WIDTH - 1 per level of a tree at most ~80 deep */
#define MAX_BLOCKS (1u << 29) /* what a lane can address */
#define LEAF(first, n) (-1 - (int32_t)((first) << 2 | (n)))
#define LEAF_FIRST(c) ((uint32_t)(-1 - (c)) >> 2)
#define LEAF_BLOCKS(c) ((uint32_t)(-1 - (c)) & 3)
#define EMPTY LEAF(0, 0)   /* a leaf of no blocks: entering it does nothing */

/* Boxes of the build are floats, rounded outward from the triangles'
   double corners, so that every union of them is conservative too. Four
   lanes, the last unused (0 in a triangle's box), so that the loops over
   them compile to single vector instructions. */
typedef struct Box {
    float lo[4], hi[4];
} Box;

/* A triangle as the build sees it: its box, its centroid, its index. The
   array of them is permuted in place as the tree is built, so the inner
   loops read it in order. */
typedef struct Prim {
    Box box;
    float c[3];
    uint32_t id;
} Prim;

/* A node of the binary tree, before the collapse. */
typedef struct BNode {
    Box box;
    uint32_t left, right;  /* children; for a leaf, right = 0 */
    uint32_t first, count; /* leaf: prim[first .. first + count - 1] */
} BNode;

typedef struct Builder {
    const qr_Scene *s;
    Prim *prim;
    BNode *bnodes;
    qrB_Node *nodes;
    size_t nn;
    qrB_Tri4 *blocks;
    double (*corners)[9];
    size_t nblocks;
    float margin;
    int threads;           /* for the loops over all triangles */
    int par_depth;         /* subtrees above this depth get threads */
    struct Leaf {          /* the collapse's leaves, their blocks filled */
        uint32_t block, first, count;  /* after it, on threads (fill_leaves) */
    } *leaves;
    size_t nleaves;
} Builder;

static void box_empty(Box *b)
{
    for (int k = 0; k < 4; k++) {
        b->lo[k] = FLT_MAX;
        b->hi[k] = -FLT_MAX;
    }
}

/* Branch-free minima and maxima: the build's inner loops are made of them. */
static void box_add(Box *b, const float p[3])
{
    for (int k = 0; k < 3; k++) {
        b->lo[k] = p[k] < b->lo[k] ? p[k] : b->lo[k];
        b->hi[k] = p[k] > b->hi[k] ? p[k] : b->hi[k];
    }
}

/* An empty c (lo = FLT_MAX, hi = -FLT_MAX) changes nothing. */
static void box_merge(Box *b, const Box *c)
{
    for (int k = 0; k < 4; k++) {
        b->lo[k] = c->lo[k] < b->lo[k] ? c->lo[k] : b->lo[k];
        b->hi[k] = c->hi[k] > b->hi[k] ? c->hi[k] : b->hi[k];
    }
}

static double box_area(const Box *b)
{
    double e[3];
    if (b->lo[0] > b->hi[0]) return 0;
    for (int k = 0; k < 3; k++) e[k] = (double)b->hi[k] - b->lo[k];
    return 2 * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0]);
}

/* A float at most x (up = 0) or at least x (up = 1), widened by margin. */
static float round_out(double x, float margin, int up)
{
    double y = up ? x + margin : x - margin;
    float f = (float)y;
    if (up ? (double)f < y : (double)f > y)
        f = nextafterf(f, up ? INFINITY : -INFINITY);
    return f;
}

/* ---- The binary build ------------------------------------------------------ */

/* The bin of a centroid coordinate; in floats, like the coordinates. The
   clamps absorb the rounding at both ends. */
static int bin_of(float c, float lo, float scale)
{
    int k = (int)((c - lo) * scale);
    return k < 0 ? 0 : k >= BINS ? BINS - 1 : k;
}

/* The cost of testing n triangles: they are tested four at a time. */
static double blocks(size_t n)
{
    return (double)((n + 3) / 4);
}

/* The bins of all three axes over some triangles (best_split). */
typedef struct Bins {
    const Builder *B;
    size_t first;
    const Box *cb;
    const float *scale;
    Box box[3][BINS];
    size_t count[3][BINS];
    pthread_mutex_t lock;
} Bins;

/* Triangles first + a .. first + b - 1 into bins of their own, then added
   to bn's under its lock: boxes merged and counts added, which give the
   same bins in any order. */
static void fill_bins(void *ud, size_t a, size_t b)
{
    Bins *bn = ud;
    Box box[3][BINS];
    size_t count[3][BINS] = {{0}};
    for (int x = 0; x < 3; x++)
        for (int k = 0; k < BINS; k++) box_empty(&box[x][k]);
    for (size_t i = bn->first + a; i < bn->first + b; i++) {
        const Prim *p = &bn->B->prim[i];
        for (int x = 0; x < 3; x++) {
            int k = bin_of(p->c[x], bn->cb->lo[x], bn->scale[x]);
            box_merge(&box[x][k], &p->box);
            count[x][k]++;
        }
    }
    pthread_mutex_lock(&bn->lock);
    for (int x = 0; x < 3; x++)
        for (int k = 0; k < BINS; k++) {
            box_merge(&bn->box[x][k], &box[x][k]);
            bn->count[x][k] += count[x][k];
        }
    pthread_mutex_unlock(&bn->lock);
}

/* Best SAH split of prim[first .. first+n-1] over BINS bins per axis. Returns
   its cost in triangle tests (DBL_MAX: no split) and sets axis and bin.
   One pass over the triangles, on threads threads, fills the bins of all
   three axes. */
static double best_split(const Builder *B, size_t first, size_t n, int threads,
                         const Box *cb, const Box *nb, int *axis, int *split)
{
    float scale[3];
    double best = DBL_MAX, area = box_area(nb);
    Bins bn;
    memset(&bn, 0, sizeof bn);
    bn.B = B;
    bn.first = first;
    bn.cb = cb;
    bn.scale = scale;
    pthread_mutex_init(&bn.lock, NULL);
    for (int a = 0; a < 3; a++) {
        double extent = (double)cb->hi[a] - cb->lo[a];
        scale[a] = extent > 0 ? (float)(BINS / extent) : 0;
        for (int k = 0; k < BINS; k++) box_empty(&bn.box[a][k]);
    }
    qrU_parallel(threads, n, fill_bins, &bn);  /* one thread for a small node */
    pthread_mutex_destroy(&bn.lock);
    const Box (*bins)[BINS] = (const Box(*)[BINS])bn.box;
    size_t (*count)[BINS] = bn.count;
    for (int a = 0; a < 3; a++) {
        if (scale[a] == 0) continue;  /* all centroids in one plane */
        /* Sweep from the right, then from the left over split positions. */
        Box right[BINS], left;
        right[BINS - 1] = bins[a][BINS - 1];
        for (int k = BINS - 2; k >= 0; k--) {
            right[k] = right[k + 1];
            box_merge(&right[k], &bins[a][k]);
        }
        size_t nl = 0;
        box_empty(&left);
        for (int s = 1; s < BINS; s++) {
            box_merge(&left, &bins[a][s - 1]);
            nl += count[a][s - 1];
            if (nl == 0 || nl == n) continue;
            double c = TRAVERSAL_COST + (box_area(&left) * blocks(nl) +
                        box_area(&right[s]) * blocks(n - nl)) / area;
            if (c < best) {
                best = c;
                *axis = a;
                *split = s;
            }
        }
    }
    return best;
}

/* qsort has no context argument: one comparator per axis, ties broken by
   the triangle's index so that the order is total and deterministic. */
#define CMP_AXIS(name, a)                                                     \
    static int name(const void *x, const void *y)                             \
    {                                                                         \
        const Prim *p = x, *q = y;                                            \
        if (p->c[a] != q->c[a]) return p->c[a] < q->c[a] ? -1 : 1;            \
        return (p->id > q->id) - (p->id < q->id);                             \
    }
CMP_AXIS(cmp_x, 0)
CMP_AXIS(cmp_y, 1)
CMP_AXIS(cmp_z, 2)

/* The rare fallback for inputs that defeat the bins: sort along the axis
   and split at the median. */
static size_t median_split(Builder *B, size_t first, size_t n, int axis)
{
    int (*cmp[3])(const void *, const void *) = {cmp_x, cmp_y, cmp_z};
    qsort(B->prim + first, n, sizeof *B->prim, cmp[axis]);
    return n / 2;
}

/* The box and the centroid box of prim[first .. first+n-1]. */
static void bounds(const Builder *B, size_t first, size_t n, Box *nb, Box *cb)
{
    box_empty(nb);
    box_empty(cb);
    for (size_t i = first; i < first + n; i++) {
        box_merge(nb, &B->prim[i].box);
        box_add(cb, B->prim[i].c);
    }
}

static long build(Builder *B, size_t *next, size_t first, size_t n, int depth,
                  const Box *nb, const Box *cb);

/* A right subtree built on a thread of its own (build). */
typedef struct Sub {
    Builder *B;
    size_t next, first, n;
    int depth;
    Box nb, cb;
    long node;
} Sub;

static void *build_sub(void *arg)
{
    Sub *t = arg;
    t->node = build(t->B, &t->next, t->first, t->n, t->depth, &t->nb, &t->cb);
    return NULL;
}

/* Builds the subtree of prim[first .. first+n-1], whose box and centroid
   box are nb and cb, its binary nodes numbered from *next on; returns its
   node or -1. The partition computes the children's boxes on the way, so
   each level reads the triangles twice (binning, partition), not three
   times. Near the root the right child is built on a thread of its own:
   a subtree of m triangles has at most 2m - 1 nodes, so the left one's
   numbers are reserved and the right one's start after them. The
   numbering then differs from a serial build's, but the tree does not
   (each subtree is a function of its triangles alone), and the collapse
   below follows the tree, not the numbers: the same BVH for any thread
   count, byte for byte (tests: the bvh suite). */
static long build(Builder *B, size_t *next, size_t first, size_t n, int depth,
                  const Box *nb, const Box *cb)
{
    size_t me = (*next)++;
    B->bnodes[me] = (BNode){*nb, 0, 0, (uint32_t)first, (uint32_t)n};
    if (n <= 1) return (long)me;

    int axis = 0, split = 0;
    /* Fewer subtrees than threads near the root: their binning on the rest. */
    double cost = best_split(B, first, n, depth < 30 ? B->threads >> depth : 1, cb, nb,
                             &axis, &split);
    size_t nl;
    Box lb, lc, rb, rc;
    if (cost == DBL_MAX || depth >= MEDIAN_DEPTH) {
        /* All centroids equal, or an input that defeats the bins. */
        if (n <= LEAF_MAX && cost == DBL_MAX) return (long)me;
        int a = 0;
        for (int k = 1; k < 3; k++)
            if (cb->hi[k] - cb->lo[k] > cb->hi[a] - cb->lo[a]) a = k;
        nl = median_split(B, first, n, a);
        bounds(B, first, nl, &lb, &lc);
        bounds(B, first + nl, n - nl, &rb, &rc);
    } else {
        if (cost >= blocks(n) && n <= LEAF_MAX) return (long)me;
        float lo = cb->lo[axis];
        float scale = (float)(BINS / ((double)cb->hi[axis] - cb->lo[axis]));
        size_t i = first, j = first + n;
        box_empty(&lb);
        box_empty(&lc);
        box_empty(&rb);
        box_empty(&rc);
        while (i < j) {
            Prim *p = &B->prim[i];
            if (bin_of(p->c[axis], lo, scale) < split) {
                box_merge(&lb, &p->box);
                box_add(&lc, p->c);
                i++;
            } else {
                box_merge(&rb, &p->box);
                box_add(&rc, p->c);
                Prim t = *p;
                *p = B->prim[--j];
                B->prim[j] = t;
            }
        }
        nl = i - first;
    }
    long l, r;
    pthread_t tid;
    Sub right = {B, *next + 2 * nl - 1, first + nl, n - nl, depth + 1, rb, rc, -1};
    if (depth < B->par_depth && n >= PAR_MIN && nl > 0 &&
        pthread_create(&tid, NULL, build_sub, &right) == 0) {
        l = build(B, next, first, nl, depth + 1, &lb, &lc);
        pthread_join(tid, NULL);
        r = right.node;
        *next = right.next;
    } else {
        l = build(B, next, first, nl, depth + 1, &lb, &lc);
        r = l < 0 ? -1 : build(B, next, first + nl, n - nl, depth + 1, &rb, &rc);
    }
    if (l < 0 || r < 0) return -1;
    B->bnodes[me].left = (uint32_t)l;
    B->bnodes[me].right = (uint32_t)r;
    return (long)me;
}

/* ---- The collapse into 8-wide nodes ---------------------------------------- */

static int is_leaf(const BNode *b)
{
    return b->right == 0;
}

/* The blocks of a binary leaf, reserved in order: returns the lane that
   refers to them; fill_leaves fills them once the collapse is done. */
static int32_t make_leaf(Builder *B, const BNode *c)
{
    uint32_t first = (uint32_t)B->nblocks, n = (c->count + 3) / 4;
    B->leaves[B->nleaves++] = (struct Leaf){first, c->first, c->count};
    B->nblocks += n;
    return LEAF(first, n);
}

/* Block q: the m (1 .. 4) triangles of prim[i0 ..] in floats relative to
   an anchor, unused lanes id -1. */
static void fill_block(const Builder *B, qrB_Tri4 *q, uint32_t i0, uint32_t m)
{
    /* The anchor: the middle of the block's box, in floats. */
    Box box;
    box_empty(&box);
    for (uint32_t i = 0; i < m; i++) box_merge(&box, &B->prim[i0 + i].box);
    memset(q, 0, sizeof *q);
    for (int a = 0; a < 3; a++)
        q->anchor[a] = (float)(((double)box.lo[a] + box.hi[a]) / 2);  /* a float's value */
    size_t j = (size_t)(q - B->blocks);
    memset(B->corners[4 * j], 0, 4 * sizeof *B->corners);
    for (uint32_t k = 0; k < 4; k++) {
        q->id[k] = -1;
        if (k >= m) continue;
        uint32_t id = B->prim[i0 + k].id;
        const qr_Triangle *t = &B->s->triangles[id];
        for (int v = 0; v < 3; v++)
            for (int a = 0; a < 3; a++) {
                double x = B->s->vertices[t->v[v]][a];
                float f = (float)(x - q->anchor[a]);
                B->corners[4 * j + k][3 * v + a] = x;
                q->p[3 * v + a][k] = f;
                if (fabsf(f) > q->reach) q->reach = fabsf(f);
            }
        q->id[k] = (int32_t)id;
    }
}

/* Leaves a .. b-1 into their blocks. Each leaf's blocks are its own, so
   on any threads the same bytes. */
static void fill_leaves(void *ud, size_t a, size_t b)
{
    Builder *B = ud;
    for (size_t l = a; l < b; l++) {
        const struct Leaf *leaf = &B->leaves[l];
        for (uint32_t j = 0; 4 * j < leaf->count; j++) {
            uint32_t m = leaf->count - 4 * j;
            fill_block(B, &B->blocks[leaf->block + j], leaf->first + 4 * j, m > 4 ? 4 : m);
        }
    }
}

/* Makes the wide node whose lanes are the binary nodes kids[0 .. n-1];
   returns its index. */
static uint32_t make_node(Builder *B, uint32_t kids[WIDTH], int n)
{
    /* Open the inner child of largest area until there are WIDTH. */
    while (n < WIDTH) {
        int pick = -1;
        double best = -1;
        for (int k = 0; k < n; k++) {
            const BNode *c = &B->bnodes[kids[k]];
            if (!is_leaf(c) && box_area(&c->box) > best) {
                best = box_area(&c->box);
                pick = k;
            }
        }
        if (pick < 0) break;
        uint32_t c = kids[pick];
        kids[pick] = B->bnodes[c].left;
        kids[n++] = B->bnodes[c].right;
    }
    uint32_t me = (uint32_t)B->nn++;  /* B->nodes has room: see build_all */
    qrB_Node *node = &B->nodes[me];
    memset(node, 0, sizeof *node);
    for (int k = 0; k < WIDTH; k++) {
        for (int a = 0; a < 3; a++) {
            node->b[a][k] = INFINITY;       /* empty: lo = +inf, hi = -inf */
            node->b[3 + a][k] = -INFINITY;
        }
        node->child[k] = EMPTY;
    }
    for (int k = 0; k < n; k++) {
        const BNode *c = &B->bnodes[kids[k]];
        for (int a = 0; a < 3; a++) {
            node->b[a][k] = round_out(c->box.lo[a], B->margin, 0);
            node->b[3 + a][k] = round_out(c->box.hi[a], B->margin, 1);
        }
        if (is_leaf(c)) {
            node->child[k] = make_leaf(B, c);
        } else {
            uint32_t sub[WIDTH] = {c->left, c->right};
            node->child[k] = (int32_t)make_node(B, sub, 2);
        }
    }
    return me;
}

/* The primitives of triangles a .. b-1 into prim[a .. b-1], on one of
   build_all's threads: a triangle of zero area, never hit, gets the id
   UINT32_MAX; big, the largest coordinate of the others, is merged under
   the lock (a maximum: the same in any order). */
typedef struct Prims {
    Builder *B;
    double big;
    pthread_mutex_t lock;
} Prims;

static void make_prims(void *ud, size_t a, size_t b)
{
    Prims *pr = ud;
    const qr_Scene *s = pr->B->s;
    double big = 0;
    for (size_t i = a; i < b; i++) {
        const double *p[3];
        double nrm[3];
        Prim *q = &pr->B->prim[i];
        for (int c = 0; c < 3; c++) p[c] = s->vertices[s->triangles[i].v[c]];
        q->id = UINT32_MAX;
        if (qrU_unit_normal(p[0], p[1], p[2], nrm) == 0) continue;  /* never hit */
        q->box.lo[3] = q->box.hi[3] = 0;
        for (int k = 0; k < 3; k++) {
            double lo = fmin(p[0][k], fmin(p[1][k], p[2][k]));
            double hi = fmax(p[0][k], fmax(p[1][k], p[2][k]));
            q->box.lo[k] = round_out(lo, 0, 0);
            q->box.hi[k] = round_out(hi, 0, 1);
            q->c[k] = (float)((p[0][k] + p[1][k] + p[2][k]) / 3);
            big = fmax(big, fmax(fabs(lo), fabs(hi)));
        }
        q->id = (uint32_t)i;
    }
    pthread_mutex_lock(&pr->lock);
    pr->big = fmax(pr->big, big);
    pthread_mutex_unlock(&pr->lock);
}

/* 0, -1 out of memory, -2 too many triangles. */
static int build_all(Builder *B, const qr_Scene *s, qrB_Bvh *bvh)
{
    size_t nt = s->ntriangles, n = 0;
    B->s = s;
    if (nt >= MAX_BLOCKS) return -2;
    B->prim = QR_MALLOC((nt + 1) * sizeof *B->prim);
    B->bnodes = QR_MALLOC((2 * nt + 1) * sizeof *B->bnodes);
    B->nodes = qrU_aligned_alloc(128, (nt + 1) * sizeof *B->nodes);
    B->blocks = qrU_aligned_alloc(64, (nt + 1) * sizeof *B->blocks);
    B->corners = qrU_aligned_alloc(64, 4 * (nt + 1) * sizeof *B->corners);
    B->leaves = QR_MALLOC((nt + 1) * sizeof *B->leaves);
    if (!B->prim || !B->bnodes || !B->nodes || !B->blocks || !B->corners || !B->leaves) return -1;
    Prims pr = {B, 0, PTHREAD_MUTEX_INITIALIZER};
    qrU_parallel(B->threads, nt, make_prims, &pr);
    pthread_mutex_destroy(&pr.lock);
    for (size_t i = 0; i < nt; i++)  /* the triangles that can be hit, in order */
        if (B->prim[i].id != UINT32_MAX) B->prim[n++] = B->prim[i];
    B->margin = (float)ldexp(pr.big, -19);
    bvh->big = pr.big;
    if (n == 0) return 0;
    Box nb, cb;
    bounds(B, 0, n, &nb, &cb);
    size_t next = 0;
    if (build(B, &next, 0, n, 0, &nb, &cb) < 0) return -1;
    /* The root: the binary root's children, or the root itself if it is a
       leaf (one lane used). At most one wide node per binary inner node
       plus this one, and at most one block per triangle: B->nodes and
       B->blocks have room for nt + 1. */
    uint32_t kids[WIDTH] = {B->bnodes[0].left, B->bnodes[0].right};
    if (is_leaf(&B->bnodes[0])) make_node(B, (uint32_t[WIDTH]){0}, 1);
    else make_node(B, kids, 2);
    qrU_parallel(B->threads, B->nleaves, fill_leaves, B);
    bvh->nodes = B->nodes;
    bvh->nnodes = B->nn;
    bvh->blocks = B->blocks;
    bvh->nblocks = B->nblocks;
    bvh->corners = B->corners;
    B->nodes = NULL;
    B->blocks = NULL;
    B->corners = NULL;
    return 0;
}

int qrB_build(qrB_Bvh *bvh, const qr_Scene *scene, qr_Error *err)
{
    return qrB_build_threads(bvh, scene, 0, err);
}

int qrB_build_threads(qrB_Bvh *bvh, const qr_Scene *scene, int threads, qr_Error *err)
{
    Builder B;
    memset(&B, 0, sizeof B);
    memset(bvh, 0, sizeof *bvh);
    if (threads <= 0) threads = qrU_cpus();
    /* Threads for the subtrees above depth d: 2^d of them at most, at
       least as many as asked for (more than cores helps the balance). */
    while (threads > 1 && (1 << B.par_depth) < 16 * threads) B.par_depth++;
    B.threads = threads;
    int rc = build_all(&B, scene, bvh);
    QR_FREE(B.prim);
    QR_FREE(B.bnodes);
    QR_FREE(B.leaves);
    qrU_aligned_free(B.nodes);
    qrU_aligned_free(B.blocks);
    qrU_aligned_free(B.corners);
    if (rc == 0) return QR_OK;
    qrB_free(bvh);
    if (rc == -2)
        return qrU_error(err, QR_EINPUT, "%s: %zu triangles: the BVH takes at "
                        "most %u", scene->name, scene->ntriangles,
                        MAX_BLOCKS - 1);
    return qrU_error(err, QR_ENOMEM, "%s: out of memory building the BVH",
                    scene->name);
}

size_t qrB_bytes(const qrB_Bvh *bvh)
{
    return bvh->nnodes * sizeof *bvh->nodes +
           bvh->nblocks * (sizeof *bvh->blocks + 4 * sizeof *bvh->corners);
}

void qrB_free(qrB_Bvh *bvh)
{
    if (!bvh) return;
    qrU_aligned_free(bvh->nodes);
    qrU_aligned_free(bvh->blocks);
    qrU_aligned_free(bvh->corners);
    memset(bvh, 0, sizeof *bvh);
}

/* ---- Queries ------------------------------------------------------------------ */

/* Bit k set where a[k] <= b[k]: one vector compare where there are vectors. */
static unsigned le4(const float a[4], const float b[4])
{
#ifdef QR_SSE
    return (unsigned)_mm_movemask_ps(_mm_cmple_ps(_mm_loadu_ps(a), _mm_loadu_ps(b)));
#else
    unsigned m = 0;
    for (int k = 0; k < 4; k++) m |= (unsigned)(a[k] <= b[k]) << k;
    return m;
#endif
}

/* The ray, prepared once: sheared for the watertight test [WBW13], in
   doubles for it and in floats for its pre-test; in floats for the boxes,
   with the slab planes to use first per axis. */
typedef struct Ray {
    double o[3];
    int kx, ky, kz;
    double sx, sy, sz;
    float fo[3], finv[3];
    float finv_far[3];       /* finv * FAR_WIDEN, for the far planes */
    int nearp[3], farp[3];   /* offsets in qrB_Node.b of the rows to use:
                                lo (0, 8, 16) or hi (24, 32, 40) */
#ifdef QR_SSE
    __m128 vo[3], vinv[3], vinv_far[3];  /* in all four lanes */
#endif
    float fsx, fsy;          /* sx, sy in floats */
    int exact_only;          /* no pre-test: coordinates too large for it,
                                or the brute-force reference */
    double tmin;             /* hits count at t > tmin only */
} Ray;

static void ray_setup(Ray *r, const qrB_Bvh *bvh, const double o[3],
                      const double d[3])
{
    memcpy(r->o, o, sizeof r->o);
    int kz = 0;
    for (int k = 1; k < 3; k++)
        if (fabs(d[k]) > fabs(d[kz])) kz = k;
    r->kz = kz;
    r->kx = (kz + 1) % 3;
    r->ky = (kz + 2) % 3;
    if (d[kz] < 0) { int s = r->kx; r->kx = r->ky; r->ky = s; }
    r->sx = d[r->kx] / d[kz];
    r->sy = d[r->ky] / d[kz];
    r->sz = 1 / d[kz];
    double big = bvh->big;
    for (int k = 0; k < 3; k++) {
        float df = (float)d[k];
        r->fo[k] = (float)o[k];
        /* A zero or tiny component (its inverse would be infinite, and 0
           times it NaN) is taken as 1e30: the ray then moves less than
           2^-100 of the scene along that axis, and a box it starts in is
           left at t >= 1e30 * margin, beyond every hit. */
        r->finv[k] = fabsf(df) >= 0x1p-100f ? 1 / df : copysignf(1e30f, df);
        r->finv_far[k] = r->finv[k] * FAR_WIDEN;
        r->nearp[k] = WIDTH * (r->finv[k] >= 0 ? k : 3 + k);
        r->farp[k] = WIDTH * (r->finv[k] >= 0 ? 3 + k : k);
#ifdef QR_SSE
        r->vo[k] = _mm_set1_ps(r->fo[k]);
        r->vinv[k] = _mm_set1_ps(r->finv[k]);
        r->vinv_far[k] = _mm_set1_ps(r->finv_far[k]);
#endif
        big = !(fabs(o[k]) <= big) ? fabs(o[k]) : big;  /* NaN sticks */
    }
    r->fsx = (float)r->sx;
    r->fsy = (float)r->sy;
    /* With every |coordinate| <= 10^18 the pre-test's values stay below
       10^38, inside the range of floats; beyond (or NaN), only the exact
       test. */
    r->exact_only = !(big <= QR_MAX_COORD);
    r->tmin = 0;
}

/* The pre-test of a block of four triangles, in floats: bit k is set unless
   the triangle of lane k certainly misses the ray's line. It is the
   watertight test's edge functions u, v, w with a bound b on their error,
   and it passes wherever the exact test could: u, v, w >= -b or all <= b.

   The bound, with e = 2^-24, R = q->reach and D the largest |coordinate| of
   the origin relative to the anchor: corners and origin, each rounded to
   floats relative to the anchor, are off by at most eR and eD, so a corner
   minus the origin is off by at most 2e(R + D) (its own rounding
   included); sheared along the ray (|sx|, |sy| <= 1, as z is the largest
   component of the direction) by at most E = 8e(R + D) (the rounding of
   sx, of the product and of the difference add 4e(R + D)); 8.5 covers the
   double test's own rounding, 2^-29 of these. A sheared coordinate, exact
   or computed, is at most m = 2(R + D) + E in magnitude (each difference
   is at most R + D, and the shear adds at most as much again); so an edge
   function x1 y2 - y1 x2 is off by at most 2 * 2mE (its inputs) + 4em^2
   (three roundings of values up to 2m^2): b = m (4E + 4em), and a margin
   of 1/16 covers the rounding of b itself; 2^-20 covers the rounding of
   m, R and D. One m for the block, not one per triangle from its own
   coordinates: a little looser, but it leaves a third of the pre-test's
   arithmetic out (docs/PERFORMANCE.md).

   E and m are both multiples of s = R + D: E = a s with a = 8.5e (1 +
   2^-20), m = c s with c = 2 (1 + 2^-20) + a, so b = s^2 c (4.25 a +
   4.25e c), the constant PRE_BOUND. It is rounded to a float from above
   2^-19 over its value, which covers that rounding and the three of s,
   s^2 and the product (each 2^-24). */
#define PRE_A (8.5 * 0x1p-24 * (1 + 0x1p-20))
#define PRE_C (2 * (1 + 0x1p-20) + PRE_A)
#define PRE_BOUND ((float)(PRE_C * (4.25 * PRE_A + 0x1.1p-22 * PRE_C) * (1 + 0x1p-19)))
static unsigned tri4_maybe(const Ray *r, const qrB_Tri4 *q)
{
    const float *ax = q->p[r->kx], *ay = q->p[r->ky], *az = q->p[r->kz];
    const float *bx = q->p[3 + r->kx], *by = q->p[3 + r->ky], *bz = q->p[3 + r->kz];
    const float *cx = q->p[6 + r->kx], *cy = q->p[6 + r->ky], *cz = q->p[6 + r->kz];
    float ox = (float)(r->o[r->kx] - q->anchor[r->kx]);
    float oy = (float)(r->o[r->ky] - q->anchor[r->ky]);
    float oz = (float)(r->o[r->kz] - q->anchor[r->kz]);
    float d = fabsf(ox) > fabsf(oy) ? fabsf(ox) : fabsf(oy);
    d = d > fabsf(oz) ? d : fabsf(oz);
    float s = q->reach + d;
    float bound = s * s * PRE_BOUND;
    float sx = r->fsx, sy = r->fsy;
    float lo[4], hi[4], neg[4], pos[4];
    for (int k = 0; k < 4; k++) {
        float za = az[k] - oz, zb = bz[k] - oz, zc = cz[k] - oz;
        float xa = (ax[k] - ox) - sx * za, ya = (ay[k] - oy) - sy * za;
        float xb = (bx[k] - ox) - sx * zb, yb = (by[k] - oy) - sy * zb;
        float xc = (cx[k] - ox) - sx * zc, yc = (cy[k] - oy) - sy * zc;
        float u = xc * yb - yc * xb;
        float v = xa * yc - ya * xc;
        float w = xb * ya - yb * xa;
        lo[k] = u < v ? u : v;
        lo[k] = lo[k] < w ? lo[k] : w;
        hi[k] = u > v ? u : v;
        hi[k] = hi[k] > w ? hi[k] : w;
        neg[k] = -bound;
        pos[k] = bound;
    }
    return le4(neg, lo) | le4(hi, pos);
}

/* [WBW13] in double precision on the scene's triangle id, whose corners a,
   b, c are p (the BVH's copy); updates hit when the triangle is hit nearer
   than hit->t (or as near, with a lower id). */
static void tri_test(const Ray *r, const double p[9], int32_t id, qrB_Hit *hit)
{
    const double *p0 = p, *p1 = p + 3, *p2 = p + 6;
    double a[3], b[3], c[3];
    for (int k = 0; k < 3; k++) {
        a[k] = p0[k] - r->o[k];
        b[k] = p1[k] - r->o[k];
        c[k] = p2[k] - r->o[k];
    }
    int kx = r->kx, ky = r->ky, kz = r->kz;
    double ax = a[kx] - r->sx * a[kz], ay = a[ky] - r->sy * a[kz];
    double bx = b[kx] - r->sx * b[kz], by = b[ky] - r->sy * b[kz];
    double cx = c[kx] - r->sx * c[kz], cy = c[ky] - r->sy * c[kz];
    double u = cx * by - cy * bx;
    double v = ax * cy - ay * cx;
    double w = bx * ay - by * ax;
    if ((u < 0 || v < 0 || w < 0) && (u > 0 || v > 0 || w > 0)) return;
    double det = u + v + w;
    if (det == 0) return;
    double t = (u * r->sz * a[kz] + v * r->sz * b[kz] + w * r->sz * c[kz]) / det;
    /* The nearest hit; of hits at the same t, the least triangle index, so
       that the answer does not depend on the order triangles are tested. */
    if (!(t > r->tmin && (t < hit->t || (t == hit->t && id < hit->tri)))) return;
    hit->t = t;
    hit->b1 = v / det;
    hit->b2 = w / det;
    hit->tri = id;
}

/* The lowest set bit of a non-zero mask. */
static int lane_of(unsigned m)
{
#ifdef __GNUC__
    return __builtin_ctz(m);
#else
    int k = 0;
    while (!(m >> k & 1)) k++;
    return k;
#endif
}

/* The lanes of block q that are in use and are not triangle skip. */
static unsigned live4(const qrB_Tri4 *q, int32_t skip)
{
#ifdef QR_SSE
    __m128i id = _mm_loadu_si128((const __m128i *)(const void *)q->id);
    __m128i out = _mm_or_si128(_mm_cmpeq_epi32(id, _mm_set1_epi32(skip)),
                               _mm_cmplt_epi32(id, _mm_setzero_si128()));
    return ~(unsigned)_mm_movemask_ps(_mm_castsi128_ps(out)) & 15;
#else
    unsigned m = 0;
    for (int k = 0; k < 4; k++)
        m |= (unsigned)(q->id[k] >= 0 && q->id[k] != skip) << k;
    return m;
#endif
}

/* The counting build's counts (qrB_Counts), nothing otherwise. */
#ifdef QRB_COUNT
_Thread_local qrB_Counts qrB_counts;
#define COUNT(what) (qrB_counts.what++)
#else
#define COUNT(what) ((void)0)
#endif

/* The blocks of a leaf: the pre-test, then the exact test where it passed. */
static void leaf_test(const Ray *r, const qrB_Bvh *bvh, int32_t leaf,
                      int32_t skip, qrB_Hit *hit)
{
    uint32_t first = LEAF_FIRST(leaf);
    const qrB_Tri4 *q = &bvh->blocks[first];
    double (*p)[9] = &bvh->corners[4 * (size_t)first];
    for (uint32_t j = 0; j < LEAF_BLOCKS(leaf); j++, q++, p += 4) {
        unsigned m = live4(q, skip);
        COUNT(blocks);
        if (!r->exact_only) m &= tri4_maybe(r, q);
        for (; m; m &= m - 1) {
            int k = lane_of(m);
            COUNT(exact);
            tri_test(r, p[k], q->id[k], hit);
        }
    }
}

#ifdef QR_SSE
/* Four lanes of box_test, whose rows start at b. */
static inline unsigned box_test4(const Ray *r, const float *b, __m128 tmax,
                                 float tnear[4])
{
    __m128 a = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(b + r->nearp[0]), r->vo[0]), r->vinv[0]);
    __m128 c = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(b + r->nearp[1]), r->vo[1]), r->vinv[1]);
    __m128 e = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(b + r->nearp[2]), r->vo[2]), r->vinv[2]);
    __m128 d = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(b + r->farp[0]), r->vo[0]), r->vinv_far[0]);
    __m128 f = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(b + r->farp[1]), r->vo[1]), r->vinv_far[1]);
    __m128 g = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(b + r->farp[2]), r->vo[2]), r->vinv_far[2]);
    __m128 t0 = _mm_max_ps(_mm_max_ps(a, c), _mm_max_ps(e, _mm_setzero_ps()));
    __m128 t1 = _mm_min_ps(_mm_min_ps(d, f), _mm_min_ps(g, tmax));
    _mm_storeu_ps(tnear, t0);
    return (unsigned)_mm_movemask_ps(_mm_cmple_ps(t0, t1));
}
#endif

_Static_assert(WIDTH == 8, "box_test tests two groups of four lanes");

/* The slab tests of a node's WIDTH lanes: a bit per lane whose box the ray
   enters before tmax, and the entry distances. The exit distances and tmax
   come widened by 2^-20 (finv_far, tf_far). An empty lane (lo = +inf, hi =
   -inf) never passes: its entry distance is +inf and its exit -inf. The
   plain loop over the lanes is what the vector version computes, four
   lanes at a time, in two groups. */
static unsigned box_test(const Ray *r, const qrB_Node *n, float tmax,
                         float tnear[WIDTH])
{
#ifdef QR_SSE
    __m128 tm = _mm_set1_ps(tmax);
    return box_test4(r, n->b[0], tm, tnear) |
           box_test4(r, n->b[0] + 4, tm, tnear + 4) << 4;
#else
    unsigned mask = 0;
    const float *b = n->b[0];
    for (int k = 0; k < WIDTH; k++) {
        float lo = 0, hi = tmax;
        for (int a = 0; a < 3; a++) {
            float t = (b[r->nearp[a] + k] - r->fo[a]) * r->finv[a];
            float u = (b[r->farp[a] + k] - r->fo[a]) * r->finv_far[a];
            lo = t > lo ? t : lo;
            hi = u < hi ? u : hi;
        }
        tnear[k] = lo;
        mask |= (unsigned)(lo <= hi) << k;
    }
    return mask;
#endif
}

/* The least float >= t, for t >= 0: one step up from a float rounded down
   is one more in its bits. */
static float float_above(double t)
{
    float f = (float)t;
    if ((double)f < t) {
        uint32_t bits;
        memcpy(&bits, &f, sizeof bits);
        bits++;
        memcpy(&f, &bits, sizeof f);
    }
    return f;
}

/* The traversal of qrB_intersect and qrB_intersect_after. Boxes are tested
   from t = 0 on whatever tmin is: still conservative. */
static inline int cast(const qrB_Bvh *bvh, const double o[3], const double d[3],
                       double tmin, double tmax, int32_t skip, qrB_Hit *hit)
{
    Ray r;
    int32_t stack[STACK];
    float dist[STACK];
    int top = 0;
    hit->t = tmax;
    hit->tri = -1;
    if (bvh->nnodes == 0) return 0;
    COUNT(rays);
    ray_setup(&r, bvh, o, d);
    r.tmin = tmin;
    float tf = float_above(tmax);   /* hit->t, rounded up to a float */
    float tf_far = tf * FAR_WIDEN;
    int32_t c = 0;                  /* the node to visit */
    for (;;) {
        if (c < 0) {
            double t = hit->t;
            leaf_test(&r, bvh, c, skip, hit);
            if (hit->t != t) {
                tf = float_above(hit->t);
                tf_far = tf * FAR_WIDEN;
            }
        } else {
            const qrB_Node *n = &bvh->nodes[c];
            float tn[WIDTH];
            COUNT(nodes);
            unsigned mask = box_test(&r, n, tf_far, tn);
            if (mask != 0) {
                int k = lane_of(mask);
                mask &= mask - 1;
                if (mask == 0) {               /* one lane: go straight on */
                    c = n->child[k];
                    continue;
                }
                int j = lane_of(mask);
                mask &= mask - 1;
                if (mask == 0) {               /* two: the farther waits */
                    int nearer = tn[j] < tn[k] ? j : k, farther = j + k - nearer;
                    stack[top] = n->child[farther];
                    dist[top++] = tn[farther];
                    c = n->child[nearer];
                    continue;
                }
                /* More: push them farthest first, visit the nearest. */
                int order[WIDTH] = {k, j}, m = 2;
                if (tn[j] > tn[k]) { order[0] = j; order[1] = k; }
                for (; mask; mask &= mask - 1) {
                    int l = lane_of(mask), i = m++;
                    while (i > 0 && tn[order[i - 1]] < tn[l]) {
                        order[i] = order[i - 1];
                        i--;
                    }
                    order[i] = l;
                }
                for (int i = 0; i < m - 1; i++) {
                    stack[top] = n->child[order[i]];
                    dist[top++] = tn[order[i]];
                }
                c = n->child[order[m - 1]];
                continue;
            }
        }
        /* Pop the nearest waiting node not beyond the hit. */
        while (top > 0 && dist[top - 1] > tf) top--;
        if (top == 0) break;
        c = stack[--top];
    }
    return hit->tri >= 0;
}

int qrB_intersect(const qrB_Bvh *bvh, const double o[3], const double d[3],
                  double tmax, int32_t skip, qrB_Hit *hit)
{
    return cast(bvh, o, d, 0, tmax, skip, hit);
}

int qrB_intersect_after(const qrB_Bvh *bvh, const double o[3],
                        const double d[3], double tmin, double tmax,
                        int32_t skip, qrB_Hit *hit)
{
    return cast(bvh, o, d, tmin, tmax, skip, hit);
}

int qrB_intersect_brute(const qrB_Bvh *bvh, const double o[3],
                           const double d[3], double tmax, int32_t skip,
                           qrB_Hit *hit)
{
    Ray r;
    hit->t = tmax;
    hit->tri = -1;
    ray_setup(&r, bvh, o, d);
    r.exact_only = 1;
    for (size_t j = 0; j < bvh->nblocks; j++)
        leaf_test(&r, bvh, LEAF(j, 1), skip, hit);  /* one block at a time */
    return hit->tri >= 0;
}
