/* bvh.c - the ray caster h(x, w) of (3.2): the first surface point hit by
   the ray from x in direction w.

   A bounding volume hierarchy over the scene's triangles of non-zero area.
   It is built as a binary tree, top-down, with the surface area heuristic
   over binned centroids [Wal07], then collapsed into 4-wide nodes, each
   holding its children's boxes as four floats per coordinate, so that one
   loop over the four lanes tests all four boxes and the compiler turns it
   into vector instructions. Children are visited nearest first; a box
   further than the hit found is not entered.

   Triangles are intersected in double precision with the watertight test of
   Woop, Benthin and Wald [WBW13]: the ray is sheared to run along +z, and
   each edge's 2D cross product is computed from the same two sheared
   corners by the same formula in both triangles that share the edge, so the
   two results are exact negatives and a ray through the seam hits at least
   one of them. Every hit at t > 0 counts: the walk starts its rays strictly
   inside a triangle (qmcrad.c, ray_origin), so a coplanar neighbour is never
   met near t = 0, and a wall meeting the floor at a corner is met at t > 0.

   Box tests must never miss a box the exact test would enter. Boxes are
   rounded outward to floats and widened by a margin of 2^-19 of the
   scene's largest coordinate, which covers the rounding of the ray's origin
   and direction to floats along the whole scene (each at most 2^-24 of
   it); the far slab distance is widened by 2^-20, which covers the rounding
   of the slab arithmetic [Ize13].

   Invariants: node 0 is the root; child[k] >= 0 is an inner node, child[k]
   = LEAF(first, count) a leaf holding tris[first .. first + count - 1], and
   EMPTY an unused lane whose box is empty (lo = +inf, hi = -inf); every box
   contains the corners of all triangles below it. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

#define BINS 16
#define LEAF_MAX 8         /* a larger node is always split */
#define TRAVERSAL_COST 1.0 /* SAH cost of a box test, per triangle test */
#define MEDIAN_DEPTH 48    /* deeper than this: split at the median */
#define STACK 256          /* 3 per level of a tree at most ~80 deep */
#define EMPTY INT32_MIN
#define LEAF(first, count) (-1 - (int32_t)((first) * LEAF_MAX + (count) - 1))
#define LEAF_FIRST(c) ((uint32_t)(-1 - (c)) / LEAF_MAX)
#define LEAF_COUNT(c) ((uint32_t)(-1 - (c)) % LEAF_MAX + 1)

/* Boxes of the build are floats, rounded outward from the triangles'
   double corners, so that every union of them is conservative too. */
typedef struct Box {
    float lo[3], hi[3];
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
    Prim *prim;
    BNode *bnodes;
    size_t nb;
    qr_BvhNode *nodes;
    size_t nn;
    float margin;
} Builder;

static void box_empty(Box *b)
{
    for (int k = 0; k < 3; k++) {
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
    for (int k = 0; k < 3; k++) {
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

/* Best SAH split of prim[first .. first+n-1] over BINS bins per axis. Returns
   its cost in triangle tests (DBL_MAX: no split) and sets axis and bin.
   One pass over the triangles fills the bins of all three axes. */
static double best_split(const Builder *B, size_t first, size_t n,
                         const Box *cb, const Box *nb, int *axis, int *split)
{
    Box bins[3][BINS];
    size_t count[3][BINS] = {{0}};
    float scale[3];
    double best = DBL_MAX, area = box_area(nb);
    for (int a = 0; a < 3; a++) {
        double extent = (double)cb->hi[a] - cb->lo[a];
        scale[a] = extent > 0 ? (float)(BINS / extent) : 0;
        for (int k = 0; k < BINS; k++) box_empty(&bins[a][k]);
    }
    for (size_t i = first; i < first + n; i++) {
        const Prim *p = &B->prim[i];
        for (int a = 0; a < 3; a++) {
            int k = bin_of(p->c[a], cb->lo[a], scale[a]);
            box_merge(&bins[a][k], &p->box);
            count[a][k]++;
        }
    }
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
            double c = TRAVERSAL_COST + (box_area(&left) * (double)nl +
                        box_area(&right[s]) * (double)(n - nl)) / area;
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

/* Builds the subtree of prim[first .. first+n-1], whose box and centroid
   box are nb and cb; returns its node or -1. The partition computes the
   children's boxes on the way, so each level reads the triangles twice
   (binning, partition), not three times. */
static long build(Builder *B, size_t first, size_t n, int depth, const Box *nb,
                  const Box *cb)
{
    size_t me = B->nb++;
    B->bnodes[me] = (BNode){*nb, 0, 0, (uint32_t)first, (uint32_t)n};
    if (n <= 1) return (long)me;

    int axis = 0, split = 0;
    double cost = best_split(B, first, n, cb, nb, &axis, &split);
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
        if (cost >= (double)n && n <= LEAF_MAX) return (long)me;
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
    long l = build(B, first, nl, depth + 1, &lb, &lc);
    if (l < 0) return -1;
    long r = build(B, first + nl, n - nl, depth + 1, &rb, &rc);
    if (r < 0) return -1;
    B->bnodes[me].left = (uint32_t)l;
    B->bnodes[me].right = (uint32_t)r;
    return (long)me;
}

/* ---- The collapse into 4-wide nodes ---------------------------------------- */

static int is_leaf(const BNode *b)
{
    return b->right == 0;
}

/* Makes the 4-wide node whose lanes are the binary nodes kids[0 .. n-1];
   returns its index. */
static uint32_t make_node(Builder *B, uint32_t kids[4], int n)
{
    /* Open the inner child of largest area until there are four. */
    while (n < 4) {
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
    qr_BvhNode *node = &B->nodes[me];
    for (int k = 0; k < 4; k++) {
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
            node->child[k] = LEAF(c->first, c->count);
        } else {
            uint32_t sub[4] = {c->left, c->right};
            node->child[k] = (int32_t)make_node(B, sub, 2);
        }
    }
    return me;
}

static int build_all(Builder *B, const qr_Scene *s, qr_Bvh *bvh)
{
    size_t nt = s->ntriangles, n = 0;
    double big = 0;
    B->prim = malloc((nt + 1) * sizeof *B->prim);
    B->bnodes = malloc((2 * nt + 1) * sizeof *B->bnodes);
    B->nodes = malloc((nt + 1) * sizeof *B->nodes);
    if (!B->prim || !B->bnodes || !B->nodes) return -1;
    for (size_t i = 0; i < nt; i++) {
        const double *p[3];
        double nrm[3];
        for (int c = 0; c < 3; c++) p[c] = s->vertices[s->triangles[i].v[c]];
        if (qr_unit_normal(p[0], p[1], p[2], nrm) == 0) continue;  /* never hit */
        Prim *q = &B->prim[n++];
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
    B->margin = (float)ldexp(big, -19);
    bvh->ntris = n;
    bvh->tris = malloc((n + 1) * sizeof *bvh->tris);
    if (!bvh->tris) return -1;
    if (n == 0) return 0;
    Box nb, cb;
    bounds(B, 0, n, &nb, &cb);
    if (build(B, 0, n, 0, &nb, &cb) < 0) return -1;
    /* The root: the binary root's children, or the root itself if it is a
       leaf (one lane used). At most one 4-wide node per binary inner node
       plus this one: B->nodes has room for nt + 1. */
    uint32_t kids[4] = {B->bnodes[0].left, B->bnodes[0].right};
    if (is_leaf(&B->bnodes[0])) make_node(B, (uint32_t[4]){0}, 1);
    else make_node(B, kids, 2);
    for (size_t i = 0; i < n; i++) {
        qr_BvhTri *t = &bvh->tris[i];
        uint32_t id = B->prim[i].id;
        for (int c = 0; c < 3; c++)
            memcpy(t->p[c], s->vertices[s->triangles[id].v[c]], sizeof t->p[c]);
        t->id = (int32_t)id;
    }
    bvh->nodes = B->nodes;
    bvh->nnodes = B->nn;
    B->nodes = NULL;
    return 0;
}

int qr_bvh_build(qr_Bvh *bvh, const qr_Scene *scene, qr_Error *err)
{
    Builder B;
    memset(&B, 0, sizeof B);
    memset(bvh, 0, sizeof *bvh);
    int rc = build_all(&B, scene, bvh);
    free(B.prim);
    free(B.bnodes);
    free(B.nodes);
    if (rc == 0) return QR_OK;
    qr_bvh_free(bvh);
    return qr_error(err, QR_ENOMEM, "%s: out of memory building the BVH",
                    scene->name);
}

size_t qr_bvh_bytes(const qr_Bvh *bvh)
{
    return bvh->nnodes * sizeof *bvh->nodes + bvh->ntris * sizeof *bvh->tris;
}

void qr_bvh_free(qr_Bvh *bvh)
{
    if (!bvh) return;
    free(bvh->nodes);
    free(bvh->tris);
    memset(bvh, 0, sizeof *bvh);
}

/* ---- Queries ------------------------------------------------------------------ */

/* The ray, prepared once: sheared for the watertight test [WBW13], and in
   floats for the boxes, with the slab planes to use first per axis. */
typedef struct Ray {
    double o[3];
    int kx, ky, kz;
    double sx, sy, sz;
    float fo[3], finv[3];
    int nearp[3], farp[3];   /* rows of qr_BvhNode.b: lo (0..2) or hi (3..5) */
} Ray;

static void ray_setup(Ray *r, const double o[3], const double d[3])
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
    for (int k = 0; k < 3; k++) {
        float df = (float)d[k];
        r->fo[k] = (float)o[k];
        /* A zero component gives slab distances 0 or +-huge, never NaN. */
        r->finv[k] = df != 0 ? 1 / df : copysignf(1e30f, df);
        r->nearp[k] = r->finv[k] >= 0 ? k : 3 + k;
        r->farp[k] = r->finv[k] >= 0 ? 3 + k : k;
    }
}

/* [WBW13]; updates hit when the triangle is hit nearer than hit->t. */
static void tri_test(const Ray *r, const qr_BvhTri *tri, qr_Hit *hit)
{
    double a[3], b[3], c[3];
    for (int k = 0; k < 3; k++) {
        a[k] = tri->p[0][k] - r->o[k];
        b[k] = tri->p[1][k] - r->o[k];
        c[k] = tri->p[2][k] - r->o[k];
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
    if (!(t > 0 && t < hit->t)) return;
    hit->t = t;
    hit->b1 = v / det;
    hit->b2 = w / det;
    hit->tri = tri->id;
}

/* The four slab tests of a node: a bit per lane whose box the ray enters
   before tmax, and the entry distances. One loop over the lanes, so that it
   compiles to vector instructions. */
static unsigned box4(const Ray *r, const qr_BvhNode *n, float tmax,
                     float tnear[4])
{
    const float *nx = n->b[r->nearp[0]], *ny = n->b[r->nearp[1]],
                *nz = n->b[r->nearp[2]], *fx = n->b[r->farp[0]],
                *fy = n->b[r->farp[1]], *fz = n->b[r->farp[2]];
    float t0[4], t1[4];
    for (int k = 0; k < 4; k++) {
        float a = (nx[k] - r->fo[0]) * r->finv[0];
        float b = (ny[k] - r->fo[1]) * r->finv[1];
        float c = (nz[k] - r->fo[2]) * r->finv[2];
        float d = (fx[k] - r->fo[0]) * r->finv[0];
        float e = (fy[k] - r->fo[1]) * r->finv[1];
        float f = (fz[k] - r->fo[2]) * r->finv[2];
        float lo = a > b ? a : b, hi = d < e ? d : e;
        lo = lo > c ? lo : c;
        hi = hi < f ? hi : f;
        t0[k] = lo > 0 ? lo : 0;
        t1[k] = (hi < tmax ? hi : tmax) * (1 + 0x1p-20f);
    }
    unsigned mask = 0;
    for (int k = 0; k < 4; k++) {
        tnear[k] = t0[k];
        mask |= (unsigned)(t0[k] <= t1[k] && n->child[k] != EMPTY) << k;
    }
    return mask;
}

static float float_above(double t)
{
    float f = (float)t;
    return (double)f < t ? nextafterf(f, INFINITY) : f;
}

int qr_bvh_intersect(const qr_Bvh *bvh, const double o[3], const double d[3],
                     double tmax, int32_t skip, qr_Hit *hit)
{
    Ray r;
    int32_t stack[STACK];
    float dist[STACK];
    int top = 0;
    hit->t = tmax;
    hit->tri = -1;
    if (bvh->nnodes == 0) return 0;
    ray_setup(&r, o, d);
    stack[top] = 0;
    dist[top++] = 0;
    while (top > 0) {
        int32_t c = stack[--top];
        float tf = float_above(hit->t);
        if (dist[top] > tf) continue;  /* beyond the hit */
        if (c < 0) {
            uint32_t first = LEAF_FIRST(c), end = first + LEAF_COUNT(c);
            for (uint32_t k = first; k < end; k++)
                if (bvh->tris[k].id != skip) tri_test(&r, &bvh->tris[k], hit);
            continue;
        }
        const qr_BvhNode *n = &bvh->nodes[c];
        float tn[4];
        unsigned mask = box4(&r, n, tf, tn);
        if (mask == 0) continue;
        if ((mask & (mask - 1)) == 0) {  /* one lane, the common case */
            int k = mask == 1 ? 0 : mask == 2 ? 1 : mask == 4 ? 2 : 3;
            stack[top] = n->child[k];
            dist[top++] = tn[k];
            continue;
        }
        /* Push the lanes hit, farthest first, so the nearest pops next. */
        int order[4], m = 0;
        for (int k = 0; k < 4; k++)
            if (mask >> k & 1) {
                int j = m++;
                while (j > 0 && tn[order[j - 1]] < tn[k]) {
                    order[j] = order[j - 1];
                    j--;
                }
                order[j] = k;
            }
        for (int j = 0; j < m; j++) {
            stack[top] = n->child[order[j]];
            dist[top++] = tn[order[j]];
        }
    }
    return hit->tri >= 0;
}

int qr_bvh_intersect_brute(const qr_Bvh *bvh, const double o[3],
                           const double d[3], double tmax, int32_t skip,
                           qr_Hit *hit)
{
    Ray r;
    hit->t = tmax;
    hit->tri = -1;
    ray_setup(&r, o, d);
    for (size_t k = 0; k < bvh->ntris; k++)
        if (bvh->tris[k].id != skip) tri_test(&r, &bvh->tris[k], hit);
    return hit->tri >= 0;
}
