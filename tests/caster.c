/* tests/caster.c - the ray caster on its own: built from bvh.c and util.c
   alone (make tests/caster), which shows that copying the caster into
   another program drags nothing else in. It casts rays from inside a
   closed box and compares every hit with the box's exact answer and with
   the brute-force cast; tests/test.c runs it and reads its last line,
   "caster: N rays, M wrong". Exit status 0 if none is wrong. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "qr_internal.h"

/* The box [0,2] x [0,3] x [0,5], two triangles a face, facing in. */
static const double corner[8][3] = {{0, 0, 0}, {2, 0, 0}, {2, 3, 0}, {0, 3, 0},
                                    {0, 0, 5}, {2, 0, 5}, {2, 3, 5}, {0, 3, 5}};
static const int quad[6][4] = {{0, 1, 2, 3}, {4, 7, 6, 5}, {0, 4, 5, 1},
                               {3, 2, 6, 7}, {0, 3, 7, 4}, {1, 5, 6, 2}};

/* The distance from o along d to the box's wall: the nearest exit. */
static double exit_distance(const double o[3], const double d[3])
{
    static const double hi[3] = {2, 3, 5};
    double t = INFINITY;
    for (int k = 0; k < 3; k++) {
        if (d[k] > 0) t = fmin(t, (hi[k] - o[k]) / d[k]);
        if (d[k] < 0) t = fmin(t, -o[k] / d[k]);
    }
    return t;
}

int main(void)
{
    qr_Triangle tri[12];
    qr_Material m;
    memset(&m, 0, sizeof m);
    for (int f = 0; f < 6; f++) {
        const int *q = quad[f];
        tri[2 * f] = (qr_Triangle){{q[0], q[1], q[2]}, 0};
        tri[2 * f + 1] = (qr_Triangle){{q[0], q[2], q[3]}, 0};
    }
    qr_Scene s = {.name = "box", .nvertices = 8,
                  .vertices = (double(*)[3])corner, .ntriangles = 12,
                  .triangles = tri, .nmaterials = 1, .materials = &m};
    qrB_Bvh bvh;
    qr_Error err;
    if (qrB_build(&bvh, &s, &err) != QR_OK) {
        printf("%s\n", err.message);
        return 1;
    }
    uint64_t x = 0x9E3779B97F4A7C15ull;  /* xorshift64: inputs only */
    int rays = 200000, wrong = 0;
    for (int i = 0; i < rays; i++) {
        double o[3], d[3], r[6];
        for (int k = 0; k < 6; k++) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            r[k] = (double)(x >> 11) * 0x1p-53;
        }
        o[0] = 0.1 + 1.8 * r[0];
        o[1] = 0.1 + 2.8 * r[1];
        o[2] = 0.1 + 4.8 * r[2];
        for (int k = 0; k < 3; k++) d[k] = 2 * r[3 + k] - 1;
        qrB_Hit a, b;
        int ha = qrB_intersect(&bvh, o, d, INFINITY, -1, &a);
        int hb = qrB_intersect_brute(&bvh, o, d, INFINITY, -1, &b);
        double t = exit_distance(o, d);
        wrong += !ha || !hb || a.tri != b.tri || a.t != b.t ||
                 fabs(a.t - t) > 1e-12 * t;
    }
    qrB_free(&bvh);
    printf("caster: %d rays, %d wrong\n", rays, wrong);
    return wrong != 0;
}
