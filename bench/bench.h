/* bench.h - what bench.c shares with the optional Embree comparison. */
#ifndef QR_BENCH_H
#define QR_BENCH_H

#include "qr_internal.h"

typedef struct BenchRays {
    size_t n;
    double (*o)[3], (*d)[3];
    int32_t *skip;       /* the triangle a ray leaves, -1 for none */
} BenchRays;

/* The box of the scene's vertices. */
void bench_bounds(const qr_Scene *s, double lo[3], double hi[3]);

/* Casts the rays through Embree 3's rtcIntersect1 on one thread, in its
   default mode or (robust) with RTC_SCENE_FLAG_ROBUST, its watertight
   one: sets Mrays/s and, unless agree is NULL, how many rays hit the same
   triangle as qmcrad's caster (or miss in both). Returns -1 when the
   bench was built without Embree. */
int bench_embree(const qr_Scene *s, const BenchRays *r, const qrB_Bvh *bvh,
                 int robust, double *mrays, size_t *agree);

#endif
