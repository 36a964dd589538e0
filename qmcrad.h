/* qmcrad.h - quasi-Monte Carlo radiosity after A. Keller (1996), in C11.

   Usage:

       qr_Error err;
       qr_Scene *scene;
       qr_Solution *sol;
       qr_Options opt = qr_options_default();
       opt.paths = 1000000;
       if (qr_scene_load(&scene, "scenes/cornell.obj", &err) != QR_OK ||
           qr_solve(&sol, scene, &opt, &err) != QR_OK)
           fprintf(stderr, "%s\n", err.message);
       else
           printf("L of element 0: %g\n", sol->elements[0].L[0]);
       qr_solution_free(sol);    (both accept NULL)
       qr_scene_free(scene);

   The library never prints and never exits: every call that can fail returns
   QR_OK (0) or a negative QR_E... code and leaves "file:line: what is wrong"
   in the caller's qr_Error. The caller owns what it passes in; every object
   returned has exactly one matching _free. */
#ifndef QMCRAD_H
#define QMCRAD_H

#include <stddef.h>
#include <stdint.h>

#define QR_VERSION "0.1.0"

/* Limits. Counts read from files are checked against these. */
#ifndef QR_MAX_VERTICES
#define QR_MAX_VERTICES 100000000
#endif
#ifndef QR_MAX_TRIANGLES
#define QR_MAX_TRIANGLES 100000000
#endif
#ifndef QR_MAX_ELEMENTS
#define QR_MAX_ELEMENTS 200000000
#endif
/* The largest vertex coordinate accepted; float boxes and squared lengths
   stay far from overflow below it. */
#ifndef QR_MAX_COORD
#define QR_MAX_COORD 1e18
#endif
#ifndef QR_MAX_LINE
#define QR_MAX_LINE (64 << 20)   /* bytes in one line of an OBJ or MTL file */
#endif
#ifndef QR_MAX_IMAGE
#define QR_MAX_IMAGE 16384   /* pixels per side */
#endif
/* Halton dimensions available: the first QR_MAX_DIMS primes. A path with j
   reflections needs 2j + 4 of them (ALGORITHM.md section 3). */
#ifndef QR_MAX_DIMS
#define QR_MAX_DIMS 4096
#endif
/* Paths per solution. Below 2^36 every Halton value is exact (halton.c) and
   the drand48 blocks of the random walk do not wrap (qmcrad.c). */
#define QR_MAX_PATHS ((uint64_t)1 << 36)

#ifdef __cplusplus
extern "C" {
#endif

/* ---- Errors ------------------------------------------------------------ */

enum {
    QR_OK = 0,
    QR_EINPUT = -1,   /* a bad scene file or bad options */
    QR_ENOMEM = -2,   /* an allocation failed */
    QR_EIO = -3,      /* a file could not be read or written */
    QR_ESTOPPED = -4  /* the progress or preview callback asked to stop */
};

typedef struct qr_Error {
    int code;
    char message[512];
} qr_Error;

/* ---- Scenes ------------------------------------------------------------ */

typedef struct qr_Material {
    char name[128];
    double kd[3];        /* diffuse reflectance rho, each in [0,1] (MTL Kd) */
    double ke[3];        /* emitted radiance Le, each >= 0 (MTL Ke) */
    double ks[3];        /* kept for later use, not used by the walk */
    double ns, ni, d, tr;
    char map_kd[256];    /* texture file named by map_Kd, "" if none */
} qr_Material;

typedef struct qr_Triangle {
    int32_t v[3];        /* 0-based vertex indices, counter-clockwise front */
    int32_t material;
} qr_Triangle;

typedef struct qr_Scene {
    char name[256];              /* the file it was read from */
    size_t nvertices;
    double (*vertices)[3];
    size_t ntriangles;           /* in file order, polygons fanned */
    qr_Triangle *triangles;
    size_t nmaterials;
    qr_Material *materials;
    size_t ndegenerate;          /* triangles of zero area */
    char *warnings;              /* "file:line: ...\n" lines, or NULL */
} qr_Scene;

/* How the loader reads files named inside a scene (mtllib, and map_* to see
   whether they exist). Returns 0 and a malloc'ed buffer the caller frees, or
   an errno value; with data == NULL it only says whether the file exists. */
typedef int (*qr_ReadFn)(void *ud, const char *path, char **data, size_t *len);

int qr_scene_load(qr_Scene **out, const char *path, qr_Error *err);
int qr_scene_parse(qr_Scene **out, const char *name, const char *obj,
                   size_t len, qr_ReadFn read, void *ud, qr_Error *err);
int qr_scene_new(qr_Scene **out, const char *name, const double (*vertices)[3],
                 size_t nvertices, const qr_Triangle *triangles,
                 size_t ntriangles, const qr_Material *materials,
                 size_t nmaterials, qr_Error *err);
void qr_scene_free(qr_Scene *scene);
int qr_read_file(void *ud, const char *path, char **data, size_t *len);

/* ---- Solving ----------------------------------------------------------- */

typedef enum qr_Sequence {
    QR_SEQ_HALTON = 0,           /* the paper's quasi-random walk */
    QR_SEQ_RANDOM = 1,           /* the same walk on drand48 numbers */
    QR_SEQ_HALTON_SCRAMBLED = 2, /* Halton, random digit permutations (seed) */
    QR_SEQ_HALTON_FAURE = 3      /* Halton, Faure's digit permutations */
} qr_Sequence;

/* "halton", "random", "halton-scrambled", "halton-faure"; NULL if unknown. */
const char *qr_sequence_name(qr_Sequence seq);
int qr_sequence_parse(const char *name, qr_Sequence *seq);

typedef struct qr_Solution qr_Solution;

/* Called after every block of paths: paths traced so far of all. With
   several threads it is called from any of them, one call at a time. A
   non-zero return stops the solve (QR_ESTOPPED), for an interrupt. */
typedef int (*qr_ProgressFn)(void *ud, uint64_t done, uint64_t total);
/* Progressive preview (figure 5 of [Kel96]): called after paths
   N-1 .. remaining have been traced, with the partial powers scaled by
   N / (N - remaining); the last call (remaining = 0) is the final result.
   A non-zero return stops the solve (QR_ESTOPPED). */
typedef int (*qr_PreviewFn)(void *ud, const qr_Solution *partial,
                            uint64_t remaining);

typedef struct qr_Options {
    uint64_t paths;          /* N, 1 .. QR_MAX_PATHS */
    qr_Sequence sequence;
    uint64_t seed;           /* random, halton-scrambled: srand48(seed) */
    int threads;             /* 0: the online CPUs; results do not depend on it */
    int subdiv;              /* split each triangle into subdiv^2 elements */
    double max_edge;         /* > 0: instead, split so no element edge is longer */
    uint64_t shard_begin;    /* trace only the paths shard_begin .. */
    uint64_t shard_end;      /* .. shard_end-1 of the N; 0, 0: all */
    uint64_t preview_every;  /* > 0: trace N-1 down to 0, preview each so many */
    qr_PreviewFn preview;
    void *preview_ud;
    qr_ProgressFn progress;
    void *progress_ud;
} qr_Options;

typedef struct qr_Element {
    int32_t tri;             /* the input triangle it belongs to */
    int32_t material;
    double p[3][3];          /* corners, counter-clockwise as the triangle's */
    double area;
    double le[3], rho[3];    /* emitted radiance, reflectance */
    double phi[3];           /* power arriving on the element, both sides */
    double L[3];             /* Le + rho phi / (pi area), (3.4) */
} qr_Element;

struct qr_Solution {
    size_t nelements;        /* rows of one input triangle are contiguous */
    qr_Element *elements;
    qr_Sequence sequence;
    uint64_t seed;
    uint64_t paths;          /* N */
    uint64_t rays;           /* rays cast */
    uint64_t untraced;       /* paths 0..untraced-1 left out by the scheduler */
    int max_reflections;     /* j of path 0 */
    int threads;
    double rho_bar;          /* area-weighted mean reflectance */
    double emitted[3];       /* P0 = sum pi A Le */
    double escaped[3];       /* power of particles that left the scene */
    double unit;             /* the fixed-point quantum of the power sums */
    double build_seconds;    /* the BVH */
    double trace_seconds;    /* the walk alone */
};

qr_Options qr_options_default(void);
int qr_solve(qr_Solution **out, const qr_Scene *scene, const qr_Options *opt,
             qr_Error *err);
void qr_solution_free(qr_Solution *sol);

/* Writes the element table (README, "Element table"). A regular file is
   written to a temporary file beside it and renamed into place; "-" is
   standard output. */
int qr_solution_save(const qr_Solution *sol, const char *path, qr_Error *err);

/* ---- Images ------------------------------------------------------------ */

typedef struct qr_Camera {
    double eye[3], at[3], up[3];
    double fov;              /* vertical field of view, degrees */
    int width, height;
} qr_Camera;

typedef struct qr_Image {
    int width, height;
    float *rgb;              /* linear radiance, rows top-down */
} qr_Image;

typedef struct qr_RenderOptions {
    qr_Camera camera;        /* width 0: qr_camera_default */
    int flat;                /* 1: raw element values, no Gouraud averaging */
    int aa;                  /* supersampling factor per axis, >= 1 */
    double crease;           /* degrees: normals further apart are not averaged */
} qr_RenderOptions;

qr_RenderOptions qr_render_options_default(void);
/* Looks along +z at the centre of the elements' box, y up, from just far
   enough for the box's front to fill the view (README). */
qr_Camera qr_camera_default(const qr_Solution *sol, int width, int height,
                            double fov);
int qr_render(qr_Image **out, const qr_Solution *sol,
              const qr_RenderOptions *opt, qr_Error *err);
void qr_image_free(qr_Image *img);

/* The exposure in stops that maps the log-average luminance of the image's
   covered pixels to 0.18; 0 for an empty image. */
double qr_auto_exposure(const qr_Image *img);
/* .ppm: 8-bit sRGB of radiance * 2^stops; .pfm: linear floats, unscaled.
   Written to a temporary file and renamed, like the table. */
int qr_image_save(const qr_Image *img, const char *path, double stops,
                  qr_Error *err);
/* Reads either format back: PFM as stored, PPM as code / 255 (sRGB values,
   not radiance). */
int qr_image_load(qr_Image **out, const char *path, qr_Error *err);
int qr_image_parse(qr_Image **out, const char *name, const unsigned char *data,
                   size_t len, qr_Error *err);

/* ---- Building blocks, exposed for tests and reuse ---------------------- */

/* The paper's scheduler (section 3.1): path i in [begin, end) of range r
   gets ranges[r].reflections reflections. Returns the number of ranges
   (at most max) and sets *untraced to the lowest index not traced. */
typedef struct qr_Range {
    uint64_t begin, end;
    int reflections;
} qr_Range;
int qr_schedule(uint64_t n, double rho_bar, qr_Range *ranges, int max,
                uint64_t *untraced);

/* phi_b(i), the radical inverse of i in base b (ALGORITHM.md section 3),
   correctly rounded to a double for 2 <= b < 65536 and i < 2^36. */
double qr_radical_inverse(uint32_t b, uint64_t i);

#ifdef __cplusplus
}
#endif

#endif /* QMCRAD_H */
