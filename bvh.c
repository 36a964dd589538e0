/* bvh.c - the ray caster h(x, w) of (3.2): the first surface point hit by
   the ray from x in direction w.

   A bounding volume hierarchy over the scene's triangles of non-zero area,
   built top-down with the surface area heuristic over binned centroids
   [Wal07], traversed nearer child first. Triangles are intersected with the
   watertight test of Woop, Benthin and Wald [WBW13]: the ray is sheared so
   that it runs along +z, and each edge's 2D cross product is computed from
   the same two sheared corners by the same formula in both triangles that
   share the edge, so the two results are exact negatives and a ray through
   the seam hits at least one of them. Boxes are tested conservatively
   [Ize13], so no box culls a triangle the exact test would hit. Every hit
   at t > 0 counts: the walk starts its rays strictly inside a triangle
   (qmcrad.c, ray_origin), so a coplanar neighbour is never met near t = 0
   and a wall meeting the floor at a corner is met at t > 0.

   Invariants: nodes are in depth-first order, the left child of inner node
   n is n + 1; a leaf holds tris[index .. index + count - 1]; every box
   contains the corners of all triangles below it. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

#define BINS 16
#define LEAF_MAX 16        /* a larger node is always split */
#define TRAVERSAL_COST 1.0 /* SAH cost of a box test, per triangle test */
#define MEDIAN_DEPTH 48    /* deeper than this: split at the median */
#define STACK 128          /* >= MEDIAN_DEPTH + log2(QR_MAX_TRIANGLES) */

typedef struct Box {
    double lo[3], hi[3];
} Box;

typedef struct Builder {
    qr_BvhTri *tris;
    double (*cent)[3];
    qr_BvhNode *nodes;
    size_t nnodes;
} Builder;

static void box_empty(Box *b)
{
    for (int k = 0; k < 3; k++) {
        b->lo[k] = DBL_MAX;
        b->hi[k] = -DBL_MAX;
    }
}

static void box_add(Box *b, const double p[3])
{
    for (int k = 0; k < 3; k++) {
        if (p[k] < b->lo[k]) b->lo[k] = p[k];
        if (p[k] > b->hi[k]) b->hi[k] = p[k];
    }
}

static void box_merge(Box *b, const Box *c)
{
    if (c->lo[0] > c->hi[0]) return;  /* empty */
    box_add(b, c->lo);
    box_add(b, c->hi);
}

static double box_area(const Box *b)
{
    double e[3];
    if (b->lo[0] > b->hi[0]) return 0;
    for (int k = 0; k < 3; k++) e[k] = b->hi[k] - b->lo[k];
    return 2 * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0]);
}

static void tri_box(const qr_BvhTri *t, Box *b)
{
    box_empty(b);
    for (int c = 0; c < 3; c++) box_add(b, t->p[c]);
}

static void swap_tris(Builder *B, size_t i, size_t j)
{
    qr_BvhTri t = B->tris[i];
    double c[3];
    memcpy(c, B->cent[i], sizeof c);
    B->tris[i] = B->tris[j];
    memcpy(B->cent[i], B->cent[j], sizeof c);
    B->tris[j] = t;
    memcpy(B->cent[j], c, sizeof c);
}

/* Puts the triangles whose centroid bin is < split first; returns how many. */
static size_t partition(Builder *B, size_t first, size_t n, int axis,
                        double lo, double scale, int split)
{
    size_t i = first, j = first + n;
    while (i < j) {
        int bin = (int)((B->cent[i][axis] - lo) * scale);
        if (bin >= BINS) bin = BINS - 1;
        if (bin < split) i++;
        else swap_tris(B, i, --j);
    }
    return i - first;
}

typedef struct Key {
    double c;   /* the centroid's coordinate on the split axis */
    size_t i;
} Key;

static int cmp_key(const void *a, const void *b)
{
    double x = ((const Key *)a)->c, y = ((const Key *)b)->c;
    return (x > y) - (x < y);
}

/* The rare fallback for pathological inputs: sort by centroid along the
   axis and split at the median index. Returns 0 when out of memory. */
static size_t median_split(Builder *B, size_t first, size_t n, int axis)
{
    Key *key = malloc(n * sizeof *key);
    qr_BvhTri *tris = malloc(n * sizeof *tris);
    double (*cent)[3] = malloc(n * sizeof *cent);
    size_t half = 0;
    if (key && tris && cent) {
        for (size_t k = 0; k < n; k++) {
            key[k].c = B->cent[first + k][axis];
            key[k].i = first + k;
        }
        qsort(key, n, sizeof *key, cmp_key);
        for (size_t k = 0; k < n; k++) {
            tris[k] = B->tris[key[k].i];
            memcpy(cent[k], B->cent[key[k].i], sizeof cent[k]);
        }
        memcpy(B->tris + first, tris, n * sizeof *tris);
        memcpy(B->cent + first, cent, n * sizeof *cent);
        half = n / 2;
    }
    free(key);
    free(tris);
    free(cent);
    return half;
}

/* Best SAH split of the node's centroids over BINS bins per axis. Returns
   the cost (in triangle tests) and sets axis and split bin. */
static double best_split(Builder *B, size_t first, size_t n, const Box *cb,
                         const Box *nb, int *axis, int *split)
{
    double best = DBL_MAX, area = box_area(nb);
    for (int a = 0; a < 3; a++) {
        double extent = cb->hi[a] - cb->lo[a];
        if (!(extent > 0)) continue;
        double scale = BINS / extent;
        Box bins[BINS], right[BINS];
        size_t count[BINS] = {0};
        for (int k = 0; k < BINS; k++) box_empty(&bins[k]);
        for (size_t i = first; i < first + n; i++) {
            Box tb;
            int k = (int)((B->cent[i][a] - cb->lo[a]) * scale);
            if (k >= BINS) k = BINS - 1;
            tri_box(&B->tris[i], &tb);
            box_merge(&bins[k], &tb);
            count[k]++;
        }
        /* Sweep from the right, then from the left over split positions. */
        right[BINS - 1] = bins[BINS - 1];
        for (int k = BINS - 2; k >= 0; k--) {
            right[k] = right[k + 1];
            box_merge(&right[k], &bins[k]);
        }
        Box left;
        size_t nl = 0;
        box_empty(&left);
        for (int s = 1; s < BINS; s++) {
            box_merge(&left, &bins[s - 1]);
            nl += count[s - 1];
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

static int build(Builder *B, size_t first, size_t n, int depth)
{
    if (depth >= STACK - 1) return QR_ENOMEM;  /* cannot happen, see STACK */
    size_t me = B->nnodes++;
    qr_BvhNode *node = &B->nodes[me];
    Box nb, cb;
    box_empty(&nb);
    box_empty(&cb);
    for (size_t i = first; i < first + n; i++) {
        Box tb;
        tri_box(&B->tris[i], &tb);
        box_merge(&nb, &tb);
        box_add(&cb, B->cent[i]);
    }
    memcpy(node->lo, nb.lo, sizeof nb.lo);
    memcpy(node->hi, nb.hi, sizeof nb.hi);
    node->index = (uint32_t)first;
    node->count = (uint32_t)n;
    if (n <= 2) return QR_OK;

    int axis = 0, split = 0;
    double cost = best_split(B, first, n, &cb, &nb, &axis, &split);
    size_t nl;
    if (cost == DBL_MAX || depth >= MEDIAN_DEPTH) {
        /* All centroids equal, or an input that defeats the bins. */
        if (n <= LEAF_MAX && cost == DBL_MAX) return QR_OK;
        int a = 0;
        for (int k = 1; k < 3; k++)
            if (cb.hi[k] - cb.lo[k] > cb.hi[a] - cb.lo[a]) a = k;
        nl = median_split(B, first, n, a);
        if (nl == 0) return QR_ENOMEM;
    } else {
        if (cost >= (double)n && n <= LEAF_MAX) return QR_OK;
        double scale = BINS / (cb.hi[axis] - cb.lo[axis]);
        nl = partition(B, first, n, axis, cb.lo[axis], scale, split);
    }
    int rc = build(B, first, nl, depth + 1);
    if (rc != QR_OK) return rc;
    B->nodes[me].count = 0;
    B->nodes[me].index = (uint32_t)B->nnodes;
    return build(B, first + nl, n - nl, depth + 1);
}

static double tri_area2(const qr_BvhTri *t)
{
    double e1[3], e2[3];
    for (int k = 0; k < 3; k++) {
        e1[k] = t->p[1][k] - t->p[0][k];
        e2[k] = t->p[2][k] - t->p[0][k];
    }
    double x = e1[1] * e2[2] - e1[2] * e2[1];
    double y = e1[2] * e2[0] - e1[0] * e2[2];
    double z = e1[0] * e2[1] - e1[1] * e2[0];
    return x * x + y * y + z * z;
}

int qr_bvh_build(qr_Bvh *bvh, const qr_Scene *scene, qr_Error *err)
{
    Builder B = {0};
    memset(bvh, 0, sizeof *bvh);
    B.tris = malloc((scene->ntriangles + 1) * sizeof *B.tris);
    B.cent = malloc((scene->ntriangles + 1) * sizeof *B.cent);
    B.nodes = malloc((2 * scene->ntriangles + 1) * sizeof *B.nodes);
    if (!B.tris || !B.cent || !B.nodes) goto nomem;

    size_t n = 0;
    for (size_t i = 0; i < scene->ntriangles; i++) {
        qr_BvhTri *t = &B.tris[n];
        for (int c = 0; c < 3; c++) {
            memcpy(t->p[c], scene->vertices[scene->triangles[i].v[c]],
                   sizeof t->p[c]);
        }
        t->id = (int32_t)i;
        if (tri_area2(t) == 0) continue;  /* never hit, see README */
        for (int k = 0; k < 3; k++)
            B.cent[n][k] = (t->p[0][k] + t->p[1][k] + t->p[2][k]) / 3;
        n++;
    }
    if (n > 0 && build(&B, 0, n, 0) != QR_OK) goto nomem;
    free(B.cent);
    bvh->tris = B.tris;
    bvh->ntris = n;
    bvh->nodes = B.nodes;
    bvh->nnodes = B.nnodes;
    return QR_OK;
nomem:
    free(B.tris);
    free(B.cent);
    free(B.nodes);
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

/* ---- Queries ------------------------------------------------------------ */

/* The ray, prepared once for the watertight test [WBW13] and the slabs. */
typedef struct Ray {
    double o[3], inv[3];
    int kx, ky, kz;
    double sx, sy, sz;
} Ray;

static void ray_setup(Ray *r, const double o[3], const double d[3])
{
    memcpy(r->o, o, sizeof r->o);
    for (int k = 0; k < 3; k++)
        /* A zero component gives slab distances 0 or +-huge, never NaN. */
        r->inv[k] = d[k] != 0 ? 1 / d[k] : copysign(1e300, d[k]);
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

/* Slab test; the far distance is widened by 4 eps >= 2 gamma_3 [Ize13]
   because each slab distance carries at most 1.5 ulp of rounding. */
static int box_test(const Ray *r, const qr_BvhNode *n, double tmax,
                    double *tnear)
{
    double t0 = 0, t1 = tmax;
    for (int k = 0; k < 3; k++) {
        double a = (n->lo[k] - r->o[k]) * r->inv[k];
        double b = (n->hi[k] - r->o[k]) * r->inv[k];
        if (a > b) { double s = a; a = b; b = s; }
        b *= 1 + 4 * DBL_EPSILON;
        if (a > t0) t0 = a;
        if (b < t1) t1 = b;
    }
    *tnear = t0;
    return t0 <= t1;
}

int qr_bvh_intersect(const qr_Bvh *bvh, const double o[3], const double d[3],
                     double tmax, int32_t skip, qr_Hit *hit)
{
    Ray r;
    uint32_t stack[STACK];
    int top = 0;
    double tn;
    hit->t = tmax;
    hit->tri = -1;
    if (bvh->nnodes == 0) return 0;
    ray_setup(&r, o, d);
    if (!box_test(&r, &bvh->nodes[0], hit->t, &tn)) return 0;
    uint32_t ni = 0;
    for (;;) {
        const qr_BvhNode *n = &bvh->nodes[ni];
        if (n->count > 0) {
            for (uint32_t k = n->index; k < n->index + n->count; k++)
                if (bvh->tris[k].id != skip) tri_test(&r, &bvh->tris[k], hit);
        } else {
            uint32_t l = ni + 1, rr = n->index;
            double tl, tr;
            int hl = box_test(&r, &bvh->nodes[l], hit->t, &tl);
            int hr = box_test(&r, &bvh->nodes[rr], hit->t, &tr);
            if (hl && hr) {
                /* Visit the nearer child first; the other waits. */
                if (tr < tl) { uint32_t s = l; l = rr; rr = s; }
                stack[top++] = rr;
                ni = l;
                continue;
            }
            if (hl) { ni = l; continue; }
            if (hr) { ni = rr; continue; }
        }
        /* Pop, skipping boxes that now lie beyond the hit found. */
        for (;;) {
            if (top == 0) return hit->tri >= 0;
            ni = stack[--top];
            if (box_test(&r, &bvh->nodes[ni], hit->t, &tn)) break;
        }
    }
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
