/* elements.c - the elements of a triangle: cut K x K into K^2 congruent
   triangles (--subdiv K, or the least K for --max-edge), on which the walk
   counts the arriving power Phi_k of ALGORITHM.md section 1 and the table
   gives one row each.

   The grid: in units of 1/K of the barycentric weights (b1, b2) of corners
   b and c, row j (0 <= j < K) holds 2(K - j) - 1 cells, the upward ones
   (i,j),(i+1,j),(i,j+1) at 2i and the downward ones (i+1,j),(i+1,j+1),
   (i,j+1) at 2i+1, after the j(2K-j) cells of the rows below; every cell
   keeps the triangle's orientation. qrE_local (qr_internal.h, inline for
   the walk) finds the cell of a point, qrE_corners the corners of a cell. */
#include <math.h>

#include "qr_internal.h"

static double longest_edge(const qr_Scene *s, const qr_Triangle *t)
{
    double m = 0;
    for (int e = 0; e < 3; e++) {
        const double *a = s->vertices[t->v[e]], *b = s->vertices[t->v[(e + 1) % 3]];
        double d = sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                        (a[2] - b[2]) * (a[2] - b[2]));
        if (d > m) m = d;
    }
    return m;
}

/* A grid point of triangle t: i/K, j/K of the way to b and c. Points on an
   edge are computed from the edge's endpoints in index order, so the two
   triangles that share the edge compute the same bits (raster.c welds
   vertices by position). */
static void grid_point(const qr_Scene *s, int32_t t, uint32_t K, uint32_t i,
                       uint32_t j, double x[3])
{
    const qr_Triangle *tr = &s->triangles[t];
    int32_t va = tr->v[0], vb = tr->v[1], vc = tr->v[2];
    int32_t p = -1, q = -1;
    uint32_t k = 0;
    if (j == 0) { p = va; q = vb; k = i; }
    else if (i == 0) { p = va; q = vc; k = j; }
    else if (i + j == K) { p = vb; q = vc; k = j; }
    if (p >= 0) {
        if (p > q) { int32_t sw = p; p = q; q = sw; k = K - k; }
        const double *a = s->vertices[p], *b = s->vertices[q];
        double f = (double)k / K;
        for (int c = 0; c < 3; c++)
            x[c] = k == 0 ? a[c] : k == K ? b[c] : a[c] + f * (b[c] - a[c]);
        return;
    }
    const double *a = s->vertices[va], *b = s->vertices[vb], *c = s->vertices[vc];
    double fb = (double)i / K, fc = (double)j / K;
    for (int m = 0; m < 3; m++)
        x[m] = a[m] + fb * (b[m] - a[m]) + fc * (c[m] - a[m]);
}

double qrE_cuts(const qr_Scene *s, const qr_Triangle *t, int subdiv,
                double max_edge)
{
    if (!(max_edge > 0)) return subdiv;
    double k = ceil(longest_edge(s, t) / max_edge);
    return k < 1 ? 1 : k;
}

/* Cell local's grid position: row j, column i, and whether it points down. */
static void cell_of(uint32_t K, size_t local, uint32_t *i, uint32_t *j, int *down)
{
    *j = 0;
    while ((size_t)(*j + 1) * (2 * K - *j - 1) <= local) ++*j;
    size_t in_row = local - (size_t)*j * (2 * K - *j);
    *i = (uint32_t)(in_row / 2);
    *down = (int)(in_row % 2);
}

void qrE_corners(const qr_Scene *s, int32_t t, uint32_t K, size_t local,
                 double p[3][3])
{
    uint32_t i, j;
    int down;
    cell_of(K, local, &i, &j, &down);
    if (!down) {
        grid_point(s, t, K, i, j, p[0]);
        grid_point(s, t, K, i + 1, j, p[1]);
        grid_point(s, t, K, i, j + 1, p[2]);
    } else {
        grid_point(s, t, K, i + 1, j, p[0]);
        grid_point(s, t, K, i + 1, j + 1, p[1]);
        grid_point(s, t, K, i, j + 1, p[2]);
    }
}

void qrE_bary(uint32_t K, size_t local, double b[3][2])
{
    uint32_t i, j;
    int down;
    cell_of(K, local, &i, &j, &down);
    static const int up_cell[3][2] = {{0, 0}, {1, 0}, {0, 1}},
                     down_cell[3][2] = {{1, 0}, {1, 1}, {0, 1}};
    for (int k = 0; k < 3; k++) {
        const int *o = down ? down_cell[k] : up_cell[k];
        b[k][0] = (double)(i + (uint32_t)o[0]) / K;
        b[k][1] = (double)(j + (uint32_t)o[1]) / K;
    }
}
