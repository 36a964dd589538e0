/* embree.c - the same rays through Embree 3 (rtcIntersect1), for the ratio
   in `make bench`. Built with -DQR_HAVE_EMBREE when <embree3/rtcore.h> is
   installed (Debian: libembree-dev); qmcrad itself never depends on it.
   Embree cannot skip the triangle a ray leaves, so its rays start at
   tnear = 1e-6 of the scene's size instead. */
#include <math.h>
#include <stdlib.h>
#include <time.h>

#include "bench.h"

#ifndef QR_HAVE_EMBREE

int bench_embree(const qr_Scene *s, const BenchRays *r, const qrB_Bvh *bvh,
                 int robust, double *mrays, size_t *agree)
{
    (void)s, (void)r, (void)bvh, (void)robust, (void)mrays, (void)agree;
    return -1;
}

#else

#include <embree3/rtcore.h>

int bench_embree(const qr_Scene *s, const BenchRays *r, const qrB_Bvh *bvh,
                 int robust, double *mrays, size_t *agree)
{
    RTCDevice dev = rtcNewDevice("threads=1");
    if (!dev) return -1;
    RTCScene scene = rtcNewScene(dev);
    if (robust) rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *vb = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0,
                                        RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                        s->nvertices);
    unsigned *ib = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0,
                                           RTC_FORMAT_UINT3, 3 * sizeof(unsigned),
                                           s->ntriangles);
    for (size_t i = 0; i < s->nvertices; i++)
        for (int k = 0; k < 3; k++)
            vb[3 * i + (size_t)k] = (float)s->vertices[i][k];
    double diag = 0, lo[3], hi[3];
    bench_bounds(s, lo, hi);
    for (int k = 0; k < 3; k++) diag = fmax(diag, hi[k] - lo[k]);
    for (size_t t = 0; t < s->ntriangles; t++)
        for (int k = 0; k < 3; k++)
            ib[3 * t + (size_t)k] = (unsigned)s->triangles[t].v[k];
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(scene);

    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    unsigned *prim = malloc(r->n * sizeof *prim);
    double sec = HUGE_VAL;
    for (int pass = 0; pass < 2; pass++) {  /* the faster of two passes */
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (size_t i = 0; i < r->n; i++) {
            struct RTCRayHit rh;
            rh.ray.org_x = (float)r->o[i][0];
            rh.ray.org_y = (float)r->o[i][1];
            rh.ray.org_z = (float)r->o[i][2];
            rh.ray.dir_x = (float)r->d[i][0];
            rh.ray.dir_y = (float)r->d[i][1];
            rh.ray.dir_z = (float)r->d[i][2];
            rh.ray.tnear = r->skip[i] >= 0 ? (float)(1e-6 * diag) : 0.0f;
            rh.ray.tfar = INFINITY;
            rh.ray.mask = 0xFFFFFFFFu;
            rh.ray.flags = 0;
            rh.ray.time = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(scene, &ctx, &rh);
            prim[i] = rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? ~0u : rh.hit.primID;
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double t = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        sec = t < sec ? t : sec;
    }
    *mrays = (double)r->n / sec / 1e6;
    if (agree) *agree = 0;
    for (size_t i = 0; agree && i < r->n; i++) {
        qrB_Hit h;
        int hit = qrB_intersect(bvh, r->o[i], r->d[i], INFINITY, r->skip[i], &h);
        *agree += hit ? prim[i] == (unsigned)h.tri : prim[i] == ~0u;
    }
    free(prim);
    rtcReleaseScene(scene);
    rtcReleaseDevice(dev);
    return 0;
}

#endif
