/* outside.c - light from outside the scene: a sky of uniform radiance over
   the hemisphere about its pole, and the sun, parallel light (or a small
   disk of uniform radiance) from one direction (docs/ALGORITHM.md section
   9). Neither is a triangle, so each needs a place for its particles to
   start from. Both start on a disk just outside the scene's bounding
   sphere, facing in, with the power that makes every irradiance inside the
   sphere exact:

   - The sky, radiance L over directions w with w . up > 0: the light
     arriving from w at any point of the sphere crossed the disk of radius
     R about c + R w, perpendicular to w, so the sky sends Phi = L (2 pi)
     (pi R^2) through those disks. A particle takes w uniform over the
     hemisphere (density 1 / 2 pi) and a uniform point of w's disk (1 / pi
     R^2), and travels along -w.
   - The sun, radiance L_s over a cone of half-angle a about s: E = L_s pi
     sin^2 a on a surface facing it. The light that reaches the sphere from
     the cone crosses one disk perpendicular to s, about c + R s, of radius
     R_d = R + 2 R tan a (a ray from a point of the sphere toward the cone
     meets the disk's plane within that of its centre). It sends Phi = E pi
     R_d^2 through it; a particle takes a uniform point of it and w from
     the cone with density cos(w, s) / (pi sin^2 a): parallel light (a =
     0) has w = s.

   The walk (walk.c) treats each as an emitter: its share of v_0 is its
   power, as for the faces (ALGORITHM.md section 3), and a particle that
   misses the scene is escaped at once. This file holds the geometry and
   the powers; walk.c's outside_start turns four numbers into a start. */
#include <math.h>
#include <string.h>

#include "qr_internal.h"

#define PI 3.14159265358979323846

static int zero3(const double v[3])
{
    return v[0] == 0 && v[1] == 0 && v[2] == 0;
}

/* v made unit, through v / max |v_k| first, so that 1e-300 and 1e300 are
   directions as well as 1: 0, or -1 for 0 or not finite. */
static int unit3(const double v[3], double out[3])
{
    double m = fmax(fabs(v[0]), fmax(fabs(v[1]), fabs(v[2])));
    if (!(m > 0) || !isfinite(m)) return -1;
    double w[3] = {v[0] / m, v[1] / m, v[2] / m};
    double n = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    for (int k = 0; k < 3; k++) out[k] = w[k] / n;
    return 0;
}

/* A colour's channels finite and >= 0: 0, or -1. */
static int colour_ok(const double c[3])
{
    for (int k = 0; k < 3; k++)
        if (!(c[k] >= 0) || !isfinite(c[k])) return -1;
    return 0;
}

int qrO_check(const qr_Outside *o, qr_Error *err)
{
    double u[3];
    if (colour_ok(o->sky))
        return qrU_error(err, QR_EINPUT, "the sky's radiance %g,%g,%g is not "
                         "three finite numbers >= 0", o->sky[0], o->sky[1], o->sky[2]);
    if (colour_ok(o->sun))
        return qrU_error(err, QR_EINPUT, "the sun's irradiance %g,%g,%g is not "
                         "three finite numbers >= 0", o->sun[0], o->sun[1], o->sun[2]);
    if (!zero3(o->sky_up) && unit3(o->sky_up, u))
        return qrU_error(err, QR_EINPUT, "the sky's up direction is not a "
                         "finite vector of non-zero length");
    if (!zero3(o->sun) && unit3(o->sun_dir, u))
        return qrU_error(err, QR_EINPUT, "the sun's direction is not a finite "
                         "vector of non-zero length");
    if (!(o->sun_radius >= 0 && o->sun_radius <= 45))
        return qrU_error(err, QR_EINPUT, "the sun's angular radius %g is not "
                         "0 .. 45 degrees", o->sun_radius);
    return QR_OK;
}

int qrO_any(const qr_Outside *o)
{
    return !zero3(o->sky) || !zero3(o->sun);
}

void qrO_sky_up(const qr_Outside *o, double up[3])
{
    static const double plus_y[3] = {0, 1, 0};
    if (unit3(o->sky_up, up)) memcpy(up, plus_y, sizeof plus_y);
}

size_t qrO_lights(const qr_Outside *o, const double lo[3], const double hi[3],
                  qrO_Light *l)
{
    double c[3], r2 = 0;
    for (int k = 0; k < 3; k++) {
        c[k] = 0.5 * (lo[k] + hi[k]);
        r2 += (hi[k] - lo[k]) * (hi[k] - lo[k]) / 4;
    }
    /* Strictly outside: the start points must not lie on the scene. */
    double radius = 1.01 * sqrt(r2) * (1 + 0x1p-20);
    size_t n = 0;
    if (!zero3(o->sky)) {
        qrO_Light *s = &l[n++];
        memset(s, 0, sizeof *s);
        qrO_sky_up(o, s->axis);
        memcpy(s->colour, o->sky, sizeof s->colour);
        s->disk = radius;
        s->gain = 2 * PI * PI * radius * radius;
    }
    if (!zero3(o->sun)) {
        qrO_Light *s = &l[n++];
        double a = o->sun_radius * (PI / 180);
        memset(s, 0, sizeof *s);
        s->sun = 1;
        unit3(o->sun_dir, s->axis);
        memcpy(s->colour, o->sun, sizeof s->colour);
        s->sin2 = sin(a) * sin(a);
        s->disk = radius + 2 * radius * tan(a);
        s->gain = PI * s->disk * s->disk;
    }
    for (size_t k = 0; k < n; k++) {
        memcpy(l[k].centre, c, sizeof c);
        l[k].radius = radius;
    }
    return n;
}
