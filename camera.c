/* camera.c - the default view of a scene (qr_camera_scene): one that
   looks into it. Scenes open toward +z (most authored for OpenGL or
   exported from Blender, McGuire's Cornell boxes) or toward -z (the
   Cornell box's own data, scenes/cornell.obj) or are closed rooms; a
   camera fixed on one side shows the first kind from behind.

   The rule: the candidate views are the six axis directions and their
   ten diagonals (the four horizontal ones, then the eight corners'), each
   from outside the scene's box, far enough for the box to fill the view
   (as qr_camera_default fits it); each is cast at 32 x 32 rays through the
   scene's own BVH, and scores the rays whose first hit is a face's front
   (its normal toward the camera: the inside of a room faces in, the
   outside of its back wall faces away). The best score wins, ties going
   to the first in that order, which begins with the old default (along
   +z), so that a scene seen as well from there keeps its view. Where no
   outside view sees fronts in a quarter of its rays (a closed room: from
   outside, only its walls' backs), the views from near each wall across
   the room, along the four horizontal axes, are scored instead, the
   longer axis first. y is up but for the views
   along y, whose up is -z or +z. A scene lit by a sky
   (qr_camera_scene_lit) is not looked at from below it. */
#include <math.h>
#include <string.h>

#include "qr_internal.h"

#define PI 3.14159265358979323846
#define GRID 32  /* rays a side of a candidate's view */

/* A view looking along f (a unit vector) at the box lo .. hi from outside,
   far enough for the box to fill it: the box's half extents across the
   view (hx, hy) and along it (hz) fix the distance as qr_camera_default's
   rule does; for an axis they are the box's own half sizes, exactly. */
static qr_Camera outside_view(const double lo[3], const double hi[3], const double f[3],
                              const double up[3], int width, int height, double fov)
{
    qr_Camera c;
    memset(&c, 0, sizeof c);
    c.fov = fov;
    c.width = width;
    c.height = height;
    double r[3], u[3], h[3];
    qrU_cross3(f, up, r);
    qrU_normalize3(r);
    qrU_cross3(r, f, u);
    for (int m = 0; m < 3; m++) {
        c.at[m] = (lo[m] + hi[m]) / 2;
        h[m] = (hi[m] - lo[m]) / 2;
    }
    double hx = fabs(r[0]) * h[0] + fabs(r[1]) * h[1] + fabs(r[2]) * h[2];
    double hy = fabs(u[0]) * h[0] + fabs(u[1]) * h[1] + fabs(u[2]) * h[2];
    double hz = fabs(f[0]) * h[0] + fabs(f[1]) * h[1] + fabs(f[2]) * h[2];
    double aspect = (double)width / height;
    double d = fmax(hy, hx / aspect) / tan(fov * PI / 360);
    double back = fmax(d + hz, 1e-9 + hz);  /* 1e-9: a flat scene seen from a point */
    for (int m = 0; m < 3; m++) c.eye[m] = c.at[m] - f[m] * back;
    memcpy(c.up, up, sizeof c.up);
    return c;
}

/* The rays of view c whose first hit is a triangle's front face. */
static int fronts_seen(const qrB_Bvh *bvh, const qr_Scene *s, const qr_Camera *c)
{
    double f[3], r[3], u[3];
    for (int m = 0; m < 3; m++) f[m] = c->at[m] - c->eye[m];
    qrU_normalize3(f);
    qrU_cross3(f, c->up, r);
    qrU_normalize3(r);
    qrU_cross3(r, f, u);
    double ty = tan(c->fov * PI / 360), tx = ty * c->width / c->height;
    int seen = 0;
    for (int j = 0; j < GRID; j++)
        for (int i = 0; i < GRID; i++) {
            double x = (2 * (i + 0.5) / GRID - 1) * tx, y = (1 - 2 * (j + 0.5) / GRID) * ty;
            double d[3];
            for (int m = 0; m < 3; m++) d[m] = f[m] + x * r[m] + y * u[m];
            qrB_Hit hit;
            if (!qrB_intersect(bvh, c->eye, d, INFINITY, -1, &hit)) continue;
            const qr_Triangle *t = &s->triangles[hit.tri];
            double n[3];
            qrU_unit_normal(s->vertices[t->v[0]], s->vertices[t->v[1]],
                            s->vertices[t->v[2]], n);
            seen += qrU_dot3(n, d) < 0;
        }
    return seen;
}

qr_Camera qr_camera_scene(const qr_Scene *s, int width, int height, double fov)
{
    return qr_camera_scene_lit(s, width, height, fov, NULL);
}

qr_Camera qr_camera_scene_lit(const qr_Scene *s, int width, int height, double fov,
                              const qr_Outside *o)
{
    double sky_up[3];
    int lit = o && qrO_any(o);
    if (lit) qrO_sky_up(o, sky_up);
    double lo[3], hi[3];
    qrS_bounds(s, lo, hi);
    if (s->ntriangles == 0)
        for (int m = 0; m < 3; m++) lo[m] = -1, hi[m] = 1;
    static const double ydir[3] = {0, 1, 0};
    const double k = 1 / sqrt(2.0), q = 1 / sqrt(3.0);
    const double dirs[18][3] = {
        {0, 0, 1}, {0, 0, -1}, {1, 0, 0}, {-1, 0, 0}, {0, -1, 0}, {0, 1, 0},
        {k, 0, k}, {-k, 0, k}, {k, 0, -k}, {-k, 0, -k},
        {q, -q, q}, {-q, -q, q}, {q, -q, -q}, {-q, -q, -q},
        {q, q, q}, {-q, q, q}, {q, q, -q}, {-q, q, -q}};
    qr_Camera best = outside_view(lo, hi, dirs[0], ydir, width, height, fov);
    qrB_Bvh bvh;
    qr_Error err;
    if (s->ntriangles == 0 || qrB_build(&bvh, s, &err) != QR_OK) return best;
    int most = -1;
    for (int v = 0; v < 18; v++) {
        /* Along y, the up is the horizontal axis z, away from the eye's
           side: a plan seen from above has -z at its top. */
        const double zup[3] = {0, 0, dirs[v][1] < 0 ? 1 : -1};
        const double *up = dirs[v][1] == 1 || dirs[v][1] == -1 ? zup : ydir;
        qr_Camera c = outside_view(lo, hi, dirs[v], up, width, height, fov);
        if (lit && qrU_dot3(dirs[v], sky_up) > 0.1)
            continue;  /* from below: undersides, which the sky does not light */
        int seen = fronts_seen(&bvh, s, &c);
        if (seen > most) {
            most = seen;
            best = c;
        }
    }
    if (4 * most < GRID * GRID) {
        /* A closed room: from near each wall, across it along a horizontal
           axis, the room's longer axis first (a tie, as every view inside
           a closed room sees fronts, goes to the view that sees most of
           it). */
        int order[4] = {0, 1, 2, 3}, inside = -1;
        if (hi[0] - lo[0] > hi[2] - lo[2]) {
            order[0] = 2, order[1] = 3, order[2] = 0, order[3] = 1;
        }
        for (int v = 0; v < 4; v++) {
            const double *f = dirs[order[v]];
            qr_Camera c = best;
            for (int m = 0; m < 3; m++) {
                double mid = (lo[m] + hi[m]) / 2;
                c.eye[m] = mid - f[m] * 0.4 * (hi[m] - lo[m]);
                c.at[m] = mid;
                c.up[m] = ydir[m];
            }
            int seen = fronts_seen(&bvh, s, &c);
            if (seen > inside && seen > most) {
                inside = seen;
                best = c;
            }
        }
    }
    qrB_free(&bvh);
    return best;
}
