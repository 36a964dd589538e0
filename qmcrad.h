/* qmcrad.h - quasi-Monte Carlo radiosity after A. Keller (1996), in C11.

   Usage (link with -lm -lpthread):

       qr_Error err;
       qr_Scene *scene = NULL;
       qr_Solution *sol = NULL;
       qr_Options opt = qr_options_default();
       opt.paths = 1000000;
       if (qr_scene_load(&scene, "scenes/cornell.obj", &err) != QR_OK ||
           qr_solve(&sol, scene, &opt, &err) != QR_OK)
           fprintf(stderr, "%s\n", err.message);
       else
           printf("L of element 0: %g\n", sol->elements[0].L[0]);
       qr_solution_free(sol);    // both take NULL, which a failure leaves
       qr_scene_free(scene);

   The library never prints and never exits: every call that can fail returns
   QR_OK (0) or a negative QR_E... code and leaves "file:line: what is wrong"
   in the caller's qr_Error. The caller owns what it passes in; every object
   returned has exactly one matching _free, which takes NULL. Calls on
   different objects may run on different threads at once; numbers are read
   and written in the "C" locale whatever the host's (setlocale). */
#ifndef QMCRAD_H
#define QMCRAD_H

#include <stddef.h>
#include <stdint.h>

#define QR_VERSION "0.1.0"

/* What the library exports. Built as libqmcrad.a (make lib) with hidden
   visibility for everything else, these are its only global names. */
#if defined(__GNUC__) && !defined(QR_NO_VISIBILITY)
#define QR_API __attribute__((visibility("default")))
#else
#define QR_API
#endif

/* Limits; each may be overridden (-DQR_MAX_...=...) where qr_internal.h's
   static assertions allow it. Counts read from files are checked against
   these. */
#ifndef QR_MAX_VERTICES
#define QR_MAX_VERTICES 100000000
#endif
#ifndef QR_MAX_TRIANGLES
#define QR_MAX_TRIANGLES 100000000
#endif
/* Elements of a solution: each takes about 250 bytes while solving (its
   row, and a power sum per thread), so 2^25 of them about 8 GB. */
#ifndef QR_MAX_ELEMENTS
#define QR_MAX_ELEMENTS (1 << 25)
#endif
/* The largest vertex coordinate accepted; float boxes and squared lengths
   stay far from overflow below it. */
#ifndef QR_MAX_COORD
#define QR_MAX_COORD 1e18
#endif
/* The smallest extent of a scene's box the walk takes: below it the ray
   caster's float boxes could not tell its triangles apart. */
#ifndef QR_MIN_EXTENT
#define QR_MIN_EXTENT 1e-18
#endif
#ifndef QR_MAX_LINE
#define QR_MAX_LINE (64 << 20)   /* bytes in one line of an OBJ or MTL file */
#endif
/* Bytes a gzip file may expand to: the loader reads OBJ and MTL files
   given gzipped (RFC 1952) whole, so this bounds a zip bomb. */
#ifndef QR_MAX_UNZIPPED
#define QR_MAX_UNZIPPED ((size_t)1 << 30)
#endif
#ifndef QR_MAX_IMAGE
#define QR_MAX_IMAGE 16384   /* pixels per side, of a picture or a texture */
#endif
/* Texels of one texture: each takes 12 bytes at level 0 and 4 more in its
   mip pyramid, so 2^25 of them about 540 MB. */
#ifndef QR_MAX_TEXELS
#define QR_MAX_TEXELS (1 << 25)
#endif
/* Samples of a picture's frame, (width * aa) * (height * aa): each takes 20
   bytes while it is drawn, so 2^26 of them 1.3 GB. */
#ifndef QR_MAX_SAMPLES
#define QR_MAX_SAMPLES (1 << 26)
#endif
/* qr_solution_compare tests a replicated value only if it is estimated
   from at least this many effective hits, ((L - Le) / se_L)^2: fewer are
   too skewed for Student's t at the family's thresholds (docs/NUMERICS.md,
   "Comparing two tables"). */
#ifndef QR_DIFF_MIN_HITS
#define QR_DIFF_MIN_HITS 200
#endif
/* Halton dimensions available: the first QR_MAX_DIMS primes. A path with j
   reflections needs 2j + 4 of them (docs/ALGORITHM.md section 3), so path 0
   has at most QR_MAX_DIMS / 2 - 3 reflections. */
#ifndef QR_MAX_DIMS
#define QR_MAX_DIMS 4096
#endif
/* Reflections of one path of the absorbing walk (qr_Walk) at the most: a
   path that reaches it ends there and its power goes to `truncated`. */
#ifndef QR_MAX_REFLECTIONS
#define QR_MAX_REFLECTIONS 4096
#endif
/* Paths per solution. Below 2^36 every Halton value is exact (halton.c) and
   the drand48 blocks of the random walk do not wrap (walk.c). */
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
    char message[5120];  /* room for a path of PATH_MAX bytes, and more */
} qr_Error;

/* ---- Scenes ------------------------------------------------------------ */

/* A texture image (docs/FORMATS.md, "Textures"): linear RGB values and their mip
   pyramid, level l of lw[l] x lh[l] texels, rows top-down. 8-bit files
   are sRGB-decoded (srgb = 1); PFM and 16-bit files are as stored. */
#define QR_TEX_LEVELS 16
typedef struct qr_Texture {
    char file[256];          /* as the MTL names it */
    int width, height;       /* level 0's */
    int levels, srgb;
    int lw[QR_TEX_LEVELS], lh[QR_TEX_LEVELS];
    float *level[QR_TEX_LEVELS];
} qr_Texture;

/* How a material uses a texture: at texture coordinates (u, v) the value
   T(o[0] + s[0] u, o[1] + s[1] v) (MTL -o, -s), repeating outside [0,1]
   unless clamp (-clamp on). */
typedef struct qr_TexMap {
    int32_t texture;         /* 1 + its index in scene->textures; 0: none */
    double o[3], s[3];
    int clamp;
} qr_TexMap;

typedef struct qr_Material {
    char name[128];
    double kd[3];        /* diffuse reflectance rho, each in [0,1] (MTL Kd) */
    double ke[3];        /* emitted radiance Le, each >= 0 (MTL Ke) */
    double ks[3];        /* specular reflectance rho_s (MTL Ks) */
    double ns;           /* its Phong exponent (MTL Ns) */
    double ni, d, tr;    /* MTL Ni, d, Tr: read and kept, not used */
    int illum;           /* MTL illum; -1 if the MTL has none. With Ks > 0:
                            3 and 5 a mirror, 0 and 1 no specular part,
                            any other (or none) a glossy Phong lobe */
    char map_kd[256];    /* texture file named by map_Kd, "" if none */
    char map_ke[256];    /* and by map_Ke */
    qr_TexMap kd_map;    /* rho(x) = kd T(u, v), texels in [0,1] */
    qr_TexMap ke_map;    /* Le(x) = ke T(u, v), texels finite, >= 0 */
} qr_Material;

typedef struct qr_Triangle {
    int32_t v[3];        /* 0-based vertex indices, counter-clockwise front */
    int32_t material;
} qr_Triangle;

/* A scene as the loader or qr_scene_new makes it. qr_solve also takes one
   filled by hand, and checks it: every index in range, every value within
   the loader's rules. */
typedef struct qr_Scene {
    char name[256];              /* the file it was read from, for messages */
    size_t nvertices;
    double (*vertices)[3];
    size_t ntriangles;           /* in file order, polygons fanned */
    qr_Triangle *triangles;
    size_t nmaterials;
    qr_Material *materials;
    size_t ntexcoords;           /* OBJ vt: (u, v) */
    double (*texcoords)[2];
    int32_t (*tri_uv)[3];        /* per triangle its corners' texcoords, or
                                    -1 (none: the plain Kd and Ke); the
                                    array NULL if no face has any */
    size_t ntextures;            /* the images the materials' maps name */
    qr_Texture *textures;
    size_t ndegenerate;          /* triangles of zero area (informative) */
    char *warnings;              /* "file:line: ...\n" lines, or NULL */
    size_t nfiles;               /* the files it was read from: the OBJ, */
    char **files;                /* its MTLs and the textures they name */
} qr_Scene;

/* How the loader reads files named inside a scene (mtllib, and map_* to see
   whether they exist). Returns 0 and a buffer of *len bytes that the loader
   frees with QR_FREE (free, unless the library was built with its own
   QR_FREE); or an errno value, or one of the QR_READ_ codes below; with
   data == NULL it only says whether the file can be read. qr_read_file is
   a plain one; qr_scene_load's also refuses what is not a regular file and
   what resolves outside the scene's folder. */
enum {
    QR_READ_NOTREG = -1001,   /* not a regular file (a FIFO, a device) */
    QR_READ_OUTSIDE = -1002,  /* resolves outside the scene's folder */
    QR_READ_LONGLINE = -1003, /* a line longer than QR_MAX_LINE */
    QR_READ_GZIP = -1004,     /* gzip data that is corrupt, cut short, or
                                 expands past QR_MAX_UNZIPPED */
    QR_READ_NOTMAGIC = -1005  /* not the kind of file asked for: its first
                                 bytes are not the format's */
};
typedef int (*qr_ReadFn)(void *ud, const char *path, char **data, size_t *len);

/* Reads the OBJ file at path (and the MTL files it names, from its folder).
   QR_OK and *out; or QR_EIO (unreadable), QR_EINPUT (a malformed file,
   "file:line: what is wrong") or QR_ENOMEM, with *out NULL. Warnings go to
   (*out)->warnings. Free with qr_scene_free. */
QR_API int qr_scene_load(qr_Scene **out, const char *path, qr_Error *err);
/* The same from the len bytes at obj. name is the file the bytes came
   from: it names the scene in messages, and mtllib files are read through
   read(ud, ...) from name's folder (the part up to its last '/'). read may
   be NULL if the scene names no file. */
QR_API int qr_scene_parse(qr_Scene **out, const char *name, const char *obj,
                          size_t len, qr_ReadFn read, void *ud, qr_Error *err);
/* A scene from arrays, which are copied (the caller keeps its own): the
   vertices, triangles (0-based vertex and material indices) and materials,
   without textures (a material's kd_map and ke_map must name none).
   The loader's rules apply (docs/FORMATS.md, "Scenes"): QR_OK and *out, or QR_EINPUT
   ("name: triangle 5: vertex index 9 out of range (8 vertices)") or
   QR_ENOMEM with *out NULL. Free with qr_scene_free. */
QR_API int qr_scene_new(qr_Scene **out, const char *name,
                        const double (*vertices)[3], size_t nvertices,
                        const qr_Triangle *triangles, size_t ntriangles,
                        const qr_Material *materials, size_t nmaterials,
                        qr_Error *err);
QR_API void qr_scene_free(qr_Scene *scene);
/* Reads a whole file for qr_ReadFn's contract, stopping with
   QR_READ_LONGLINE once a line is longer than QR_MAX_LINE; ud is unused. */
QR_API int qr_read_file(void *ud, const char *path, char **data, size_t *len);

/* ---- Solving ----------------------------------------------------------- */

/* The numbers that drive the walk: path i of N takes vector i (the paper's
   indexing) of one of these. The default is halton-scrambled with seed 0,
   a departure from the paper measured in docs/EXPERIMENTS.md (experiment
   3): plain Halton's low indices, which the scheduler gives the longest
   paths, bounce along the normals. */
typedef enum qr_Sequence {
    QR_SEQ_HALTON = 0,           /* the paper's quasi-random walk */
    QR_SEQ_RANDOM = 1,           /* the same walk on drand48 numbers (seed) */
    QR_SEQ_HALTON_SCRAMBLED = 2, /* Halton, random digit permutations (seed) */
    QR_SEQ_HALTON_FAURE = 3,     /* Halton, Faure's digit permutations */
    QR_SEQ_HALTON_SKIP = 4,      /* halton, path i on vector i + 1 */
    QR_SEQ_FAURE_SKIP = 5,       /* halton-faure, path i on vector i + 1 */
    QR_SEQ_HALTON_OWEN = 6       /* Halton, Owen's nested scramble (seed) */
} qr_Sequence;

/* "halton", "random", "halton-scrambled", "halton-faure", "halton-skip",
   "faure-skip", "halton-owen"; NULL if seq is none of them. */
QR_API const char *qr_sequence_name(qr_Sequence seq);
/* The sequence of that name to *seq: 0, or -1 (unknown; *seq unchanged). */
QR_API int qr_sequence_parse(const char *name, qr_Sequence *seq);
/* 1 if seq depends on qr_Options.seed (random, halton-scrambled,
   halton-owen: the randomized ones, which replicas take), else 0. */
QR_API int qr_sequence_seeded(qr_Sequence seq);

/* How a path goes on after a reflection (docs/NUMERICS.md, "Departures").
   Both decide by the path's index alone, as the paper's scheduler does:
   path i continues past a reflection while i + c < N S, S the product of
   the survival rates of the reflections so far.
   QR_WALK_ABSORB (the default): the survival rate is the surface's own
   reflectance q = max_c rho_c, the power is multiplied by rho / q (at most
   1), c = 1/2. It converges wherever the series does, with bounded
   weights; a path ends at QR_MAX_REFLECTIONS at the latest.
   QR_WALK_PAPER: [Kel96] 3.1 exactly: the rate is rho_bar everywhere (the
   scheduler), the power is multiplied by rho / rho_bar (3.3), c = 1; it
   leaves out every reflection past the scheduler's last. */
typedef enum qr_Walk {
    QR_WALK_ABSORB = 0,
    QR_WALK_PAPER = 1
} qr_Walk;

/* "absorb", "paper"; NULL if unknown. */
QR_API const char *qr_walk_name(qr_Walk walk);
/* The walk of that name to *walk: 0, or -1 (unknown; *walk unchanged). */
QR_API int qr_walk_parse(const char *name, qr_Walk *walk);

typedef struct qr_Solution qr_Solution;

/* Where a path stopped only because of N (the paper's schedule, or the
   absorbing walk's survival by the index): the particle as it arrived at
   a hit, after its deposit there. At a larger N the same path goes on
   from here (qr_resume); that is all a continuation needs of it. */
typedef struct qr_Stop {
    uint64_t path;           /* i */
    int32_t tri;             /* the triangle hit */
    uint16_t reflections;    /* l, its diffuse reflections before the hit */
    uint16_t segment;        /* the ray that made the hit, 0 the first */
    double b[2];             /* the hit's barycentric coordinates */
    double d[3];             /* the direction it arrived in */
    double power[3];         /* what it deposited (the walk's units) */
    double survival;         /* absorbing walk: q_0 ... of the hits before */
} qr_Stop;

/* A power sum: an unsigned 128-bit integer in two halves, value hi 2^64 +
   lo (C11 has no 128-bit type). */
typedef struct qr_Sum {
    uint64_t lo, hi;
} qr_Sum;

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

/* Light from outside the scene (qr_Options.outside; docs/ALGORITHM.md
   section 9): a sky of uniform radiance over the hemisphere about sky_up,
   and the sun, parallel light (or a disk of angular radius sun_radius)
   from direction sun_dir with irradiance sun on a surface facing it. Both
   start particles on a disk outside the scene's bounding sphere, facing
   in; all zero: none. */
typedef struct qr_Outside {
    double sky[3];           /* radiance, >= 0; 0, 0, 0: no sky */
    double sky_up[3];        /* the sky's pole; 0, 0, 0: +y */
    double sun[3];           /* irradiance, >= 0; 0, 0, 0: no sun */
    double sun_dir[3];       /* toward the sun, any length > 0 */
    double sun_radius;       /* degrees, 0 .. 45; 0: parallel light */
} qr_Outside;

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
    int replicas;            /* R >= 2: R randomized solves of about N / R
                                paths, their mean and its standard error
                                (a seeded sequence only); 0, 1: one */
    qr_Walk walk;            /* QR_WALK_ABSORB (0, the default) or _PAPER */
    int keep_stops;          /* 1: the solution keeps its stops and, if a
                                callback stops it, is returned still, as a
                                state to resume (qr_solve, qr_resume) */
    int no_specular;         /* 1: Ks ignored, the diffuse-only walk of
                                earlier versions, byte for byte */
    qr_Outside outside;      /* the sky and the sun; zeroed: none */
    /* One solve on several processes (qmcrad-mpi): this one traces part
       `part` (0 .. parts-1) of the paths (of the shard, if one is set),
       the part-th of `parts` contiguous blocks, and then calls combine,
       which must add the other parts' into sol->sums (3 (nelements + 2 +
       nlevels) 128-bit sums: integers, so in any order), sum sol->rays and
       take the largest max_reflections: an all-reduce, after which every
       process holds the whole solve's solution, its rows computed from
       the sums as one process computes them. Each of a replicated solve's
       replicas is combined so. combine returns 0, or non-zero to fail the
       solve (QR_EIO). Not with keep_stops or previews. parts 0 or 1: one
       process. */
    int part, parts;
    int (*combine)(void *ud, qr_Solution *sol);
    void *combine_ud;
} qr_Options;

typedef struct qr_Element {
    int32_t tri;             /* the input triangle it belongs to */
    int32_t material;
    double p[3][3];          /* corners, counter-clockwise as the triangle's */
    double area;
    double le[3], rho[3];    /* emitted radiance, reflectance */
    double phi[3];           /* power arriving on the element, both sides */
    double L[3];             /* Le + rho phi / (pi area), (3.4) */
    double se_L[3];          /* its standard error over the replicas; 0: one */
} qr_Element;

struct qr_Solution {
    size_t nelements;        /* rows of one input triangle are contiguous */
    qr_Element *elements;
    qr_Sequence sequence;
    uint64_t seed;
    uint64_t paths;          /* N */
    uint64_t rays;           /* rays cast */
    uint64_t untraced;       /* paths 0..untraced-1 left out by the scheduler */
    int max_reflections;     /* the most any path made (paper: path 0's j) */
    int threads;
    double rho_bar;          /* area-weighted mean reflectance */
    double emitted[3];       /* P0: the faces', the sky's and the sun's
                                power, each also apart: */
    double emitted_faces[3]; /* sum pi A Le */
    double emitted_sky[3];   /* what their start disks send in (qr_Outside;
                                what misses the scene is escaped) */
    double emitted_sun[3];
    double escaped[3];       /* power of particles that left the scene */
    double truncated[3];     /* power the walk left out: what particles still
                                carried (rho w) when nothing stood for their
                                continuation; emitted = absorbed + escaped +
                                truncated, absorbed = sum (1 - rho) phi */
    qr_Walk walk;
    int specular;            /* 1 if some material reflected specularly
                                ([Kel96] 3.2; the table's L is then the
                                diffuse radiance alone) */
    double growth;           /* max over surfaces and channels of q (rho /
                                q)^2, what one reflection can multiply a
                                path's expected squared power by; above 1
                                the estimate is heavy-tailed */
    double unit;             /* the fixed-point quantum of the power sums
                                per path: 2^sum_exp / N */
    int sum_exp;             /* phi = sum 2^sum_exp / N (docs/NUMERICS.md) */
    double build_seconds;    /* the BVH */
    double trace_seconds;    /* the walk alone */
    int replicas;            /* 1, or R: the mean of R solves, with se_L */
    double area_L[3];        /* sum_k A_k L_k of the replicas' mean, and */
    double se_area_L[3];     /* its standard error over the replicas (one
                                number whose se needs no covariances: what
                                qmcrad diff tests a shift of every L by);
                                0 for one solve */
    /* What a partial keeps (qr_partial_save, qmcrad merge): the integer
       power sums, phi = sum 2^sum_exp / N; NULL for replicas. Rows: one
       per element, then escaped, truncated, and nlevels more (the paper's
       walk: the power reflected at each depth, of which the share its
       schedule leaves out is truncated, docs/NUMERICS.md). */
    qr_Sum (*sums)[3];
    int nlevels;
    /* What a continuation needs besides (qr_Options.keep_stops): every
       path that stopped because of N, in path order, and the paths whose
       deposits are in the sums: the shard, or less in a run interrupted
       (done: ndone intervals [begin, end), in order). */
    qr_Stop *stops;
    size_t nstops;
    int state;               /* 1: a run's state (keep_stops, or read from
                                one): its stops are all a continuation
                                needs; 0: a plain partial or solution */
    uint64_t (*done)[2];
    size_t ndone;
    uint64_t shard_begin, shard_end;  /* the paths traced: begin .. end-1 */
    uint64_t scene_hash;     /* of the scene and the options that matter */
};

/* N = 10^6, halton-scrambled with seed 0, the absorbing walk, one element
   per triangle, all paths, all CPUs. */
QR_API qr_Options qr_options_default(void);
/* The quasi-random walk on scene, which must outlive the call only. The
   scene is checked first with the loader's rules (a hand-filled qr_Scene
   too), then the options. QR_OK and *out; QR_EINPUT (a bad scene or bad
   options), QR_ENOMEM, or QR_ESTOPPED (a callback asked to stop), with a
   message and *out NULL; but with opt->keep_stops a stopped solve gives
   QR_ESTOPPED and *out, the state of the paths it traced (qr_resume
   finishes it). Free with qr_solution_free. */
QR_API int qr_solve(qr_Solution **out, const qr_Scene *scene,
                    const qr_Options *opt, qr_Error *err);
/* The continuation of state (a solution of N paths that kept its stops,
   opt->keep_stops, or a state read by qr_partial_load) to opt->paths >= N
   paths: the state's paths go on from their stops, the paths it did not
   trace are traced, and its shard, if it ended at N, grows to end at the
   new N. The solution is the direct run's, bit for bit (docs/NUMERICS.md,
   "Continuation"). opt must name the state's scene and options (no
   shard, no replicas). Returns as qr_solve; QR_EINPUT also for a state of
   another scene, options or version, or of a larger N. */
QR_API int qr_resume(qr_Solution **out, const qr_Scene *scene, const qr_Options *opt,
                     const qr_Solution *state, qr_Error *err);
QR_API void qr_solution_free(qr_Solution *sol);

/* ---- One path, step by step ------------------------------------------- */

/* What qr_trace_path tells of a path: its start, then every segment's end,
   a hit or an escape. */
enum { QR_PATH_START = 1, QR_PATH_HIT = 2, QR_PATH_ESCAPE = 3 };
typedef struct qr_PathEvent {
    int kind;
    int segment;             /* HIT, ESCAPE: l, 0 for the ray from the emitter */
    const double *coords;    /* START: the path's numbers v_0 .. v_{2j+3} */
    int ncoords;
    size_t emitter;          /* START: the emitter chosen by v_0 */
    int32_t tri;             /* START: its triangle; HIT: the one hit */
    size_t element;          /* HIT: the element the power is deposited on */
    double t;                /* HIT: the distance along d */
    double x[3];             /* START: x_0; HIT: the hit point; ESCAPE: origin */
    double d[3];             /* the segment's direction */
    double power[3];         /* START: w_0; HIT: the deposit; ESCAPE: lost */
    int reflected;           /* HIT: 1 if the path goes on, with weight */
    double after[3];         /* w rho / q (paper: w rho / rho_bar, (3.3)) */
    uint64_t path;           /* the path's index i */
} qr_PathEvent;
typedef void (*qr_PathFn)(void *ud, const qr_PathEvent *ev);
/* Traces path i of the N-path solution opt describes, alone, calling fn
   for each step: the deposits of paths 0 .. N-1 summed are the solution's
   phi (to its fixed-point rounding). QR_OK; QR_EINPUT for a bad scene or
   options, i >= N, or a path the scheduler never traces; QR_ENOMEM. */
QR_API int qr_trace_path(const qr_Scene *scene, const qr_Options *opt,
                         uint64_t i, qr_PathFn fn, void *ud, qr_Error *err);
/* The same for paths begin .. end-1 in order, on one walk (one BVH), the
   paths the scheduler never traces skipped: the particle cloud of [Kel96]
   section 5 (qmcrad --particles), the same events whatever the threads of
   a solve, but START's ncoords 0 (its numbers are not told). QR_OK;
   QR_EINPUT (a bad scene or options, end > N, begin > end), QR_ENOMEM,
   or QR_ESTOPPED if opt->progress asked to stop (it is called every 4096
   paths). */
QR_API int qr_trace_paths(const qr_Scene *scene, const qr_Options *opt,
                          uint64_t begin, uint64_t end, qr_PathFn fn, void *ud,
                          qr_Error *err);
/* The same with every START's numbers told, as qr_trace_path tells them
   (qmcrad trace --path A:B). */
QR_API int qr_trace_paths_told(const qr_Scene *scene, const qr_Options *opt,
                               uint64_t begin, uint64_t end, qr_PathFn fn,
                               void *ud, qr_Error *err);

/* Writes the particle cloud of the N-path solve opt describes (README,
   "The particle cloud"): every deposit in path order, traced again on one
   thread (qr_trace_paths), so the same bytes for any opt->threads. Written
   like the table. QR_OK, or the error of qr_trace_paths or QR_EIO. */
QR_API int qr_particles_save(const qr_Scene *scene, const qr_Options *opt,
                             const char *path, qr_Error *err);
/* Writes the element table (docs/FORMATS.md, "The element table"). A regular file
   is written to a temporary file beside it and renamed into place; "-" is
   standard output. QR_OK, or QR_EIO with the message (the file is then
   left as it was). */
QR_API int qr_solution_save(const qr_Solution *sol, const char *path,
                            qr_Error *err);
/* Writes a partial (docs/FORMATS.md, "Partials"): sol's integer power
   sums, the paths it traced and what its table needs, to be merged with
   the partials of the other paths of the same solution. Like the table:
   QR_OK or QR_EIO; QR_EINPUT if sol has no sums (a mean of replicas). */
QR_API int qr_partial_save(const qr_Solution *sol, const char *path,
                           qr_Error *err);
/* Reads a partial or a state (qr_partial_save): its header, rows, sums
   and stops, phi and L computed from the sums. QR_OK and *out; QR_EINPUT
   ("file:line: ..."; a partial of an earlier version, a truncated or a
   corrupt file, by its checksum), QR_EIO, QR_ENOMEM, with *out NULL. */
QR_API int qr_partial_load(qr_Solution **out, const char *path, qr_Error *err);
/* The same from the len bytes at data; name is for messages. */
QR_API int qr_partial_parse(qr_Solution **out, const char *name, const char *data,
                            size_t len, qr_Error *err);
/* The solution of n partials of one solution that together trace its
   paths 0 .. N-1 exactly once: their sums added, the rows computed as one
   run computes them, so that its table is the one run's byte for byte
   (but for the _seconds lines, and threads, the first partial's).
   QR_OK and *out; QR_EINPUT ("file:line: ..." for a malformed partial;
   partials of different solutions; a gap or an overlap, named), QR_EIO,
   QR_ENOMEM, with *out NULL. Free with qr_solution_free. */
QR_API int qr_partials_merge(qr_Solution **out, const char *const *paths,
                             size_t n, qr_Error *err);
/* Recomputes sol's phi, L, escaped and truncated from its integer sums
   (set by a caller that added other shards' sums into them, as an MPI
   reduction does), exactly as a solve computes them from its own. Nothing
   if sol has no sums. */
QR_API void qr_solution_resum(qr_Solution *sol);
/* Reads a table back: the header's numbers and every row (the elements'
   corners are not in a table: they are left 0). QR_OK and *out; QR_EIO, or
   QR_EINPUT ("file:line: what is wrong") for anything that is not such a
   table, or QR_ENOMEM, with *out NULL. Free with qr_solution_free. */
QR_API int qr_solution_load(qr_Solution **out, const char *path,
                            qr_Error *err);
/* The same from the len bytes at data; name is for messages. */
QR_API int qr_solution_parse(qr_Solution **out, const char *name,
                             const char *data, size_t len, qr_Error *err);

/* How two solutions of one scene differ, in L (qmcrad diff): l1 and rms
   relative to B, sum_k A_k sum_c |L_a - L_b| / sum_k A_k sum_c |L_b| and
   the same in squares; max the largest |L_a - L_b| / |L_b| (L_b != 0), at
   element max_element, channel max_channel; zero_mismatch the elements
   where L_b = 0 and L_a is not.
   Where either has error bars (replicas >= 2, se_L), every element and
   channel is a test of "the two are estimates of one value": t = (L_a -
   L_b) / sqrt(se_a^2 + se_b^2), two-sided p from Student's t with the
   Welch-Satterthwaite degrees of freedom of the replica counts. Only where
   every replicated table has se > 0: a value with se 0 on a replicated side
   (no replica hit it) and unequal L is counted in unhit, not tested; one
   estimated from too few hits to be near normal, in few. The
   area-weighted totals area_L are three more tests where both tables
   carry their se (se_area_L). The family is decided by Holm's step-down
   at alpha, weighted: the totals 1/6 of alpha each (if present), the
   values the rest equally, so that two independent correct runs are
   called different with probability at most alpha, whatever the count.
   beyond counts |t| > sigma: the plain per-value cut. */
typedef struct qr_Difference {
    double l1, rms, max;
    size_t max_element;
    int max_channel;
    size_t zero_mismatch;
    int have_se;
    double worst_z;          /* the largest |t| of a value, and where */
    size_t worst_z_element;
    int worst_z_channel;
    size_t beyond;           /* values with |t| > sigma */
    size_t tested;           /* values tested (se > 0 where replicated) */
    size_t unhit;            /* values with se 0 on a replicated side and
                                unequal L: hit by one run only, not tested */
    size_t few;              /* values a replicated side estimates from
                                fewer than QR_DIFF_MIN_HITS effective hits,
                                ((L - Le) / se_L)^2: too far from the
                                normal law to test, not tested */
    double dof_min, dof_max; /* the values' degrees of freedom */
    size_t observed[3];      /* values with |t| beyond 2, 3 and 4 */
    double expected[3];      /* the same expected if the tables agree:
                                sum of P(|T_nu| > k) over the values */
    int have_totals;         /* both have se_area_L (or one, one solve) */
    double total_t[3];       /* t of the area-weighted totals, per channel */
    double alpha;
    double min_adjusted;     /* the family's smallest adjusted p-value */
    int min_is_total;        /* 1: it is a total's (channel min_channel) */
    size_t min_element;
    int min_channel;
    size_t rejected;         /* hypotheses Holm rejects at alpha */
    int differ;              /* rejected > 0 */
} qr_Difference;
/* qr_solution_compare at alpha = 0.01. */
QR_API int qr_solution_compare(const qr_Solution *a, const qr_Solution *b,
                               double sigma, qr_Difference *d, qr_Error *err);
/* The same at the family-wise false-alarm rate alpha, in (0, 1). */
QR_API int qr_solution_compare_at(const qr_Solution *a, const qr_Solution *b,
                                  double sigma, double alpha, qr_Difference *d,
                                  qr_Error *err);
/* Two-sided p-value of Student's t with nu > 0 degrees of freedom,
   P(|T| >= |t|), by the regularized incomplete beta I_x(nu/2, 1/2),
   x = nu / (nu + t^2); relative error about 1e-13 down to 1e-300. */
QR_API double qr_student_p(double t, double nu);

/* ---- Images ------------------------------------------------------------ */

typedef struct qr_Camera {
    double eye[3], at[3], up[3];
    double fov;              /* vertical field of view, degrees */
    int width, height;
} qr_Camera;

typedef struct qr_Image {
    int width, height;
    float *rgb;              /* linear radiance, rows top-down */
    int display;             /* 1: each pixel the mean of its samples as
                                the display shows them, clamped to
                                [0, 2^-stops] (qr_RenderOptions.display) */
    double stops;            /* that exposure; 0 if display is 0 */
    uint64_t rays[3];        /* qr_render_trace: the rays it cast, camera
                                and specular, shadow, gather; 0 otherwise */
    double seconds;          /* qr_render_trace: the tracing's time */
} qr_Image;

typedef struct qr_RenderOptions {
    qr_Camera camera;        /* width 0: qr_camera_default */
    int flat;                /* 1: raw element values, no Gouraud averaging */
    int aa;                  /* supersampling factor per axis, >= 1 */
    double crease;           /* degrees: normals further apart are not averaged */
    const qr_Scene *scene;   /* the solved scene, whose textures then
                                modulate the picture ([Kel96] section 5);
                                NULL: each element its L */
    int display;             /* 1: with aa > 1, samples clamped to the
                                display's range before they are averaged
                                (a lamp's edge a ramp, not a stair); 0:
                                radiance averaged, for measuring (PFM) */
    int have_exposure;       /* display's exposure in stops: exposure, or */
    double exposure;         /* with have_exposure 0, the samples' own */
    /* qr_render_trace only: per camera sample, shadow rays and gather
       rays at each diffuse hit (0: 16 each), the specular depth (0: 8),
       threads (0: the online CPUs). */
    int shadow_rays, gather_rays, trace_depth, threads;
    /* qr_render_trace: the solve's options, whose particle cloud (the
       first hits of min(N, 2^17) of its paths) gives each element the
       emitters whose light reached it, the importance of its shadow rays
       ([Kel96] section 5, [SWZ96]); NULL: emitters by power alone. */
    const qr_Options *walk;
} qr_RenderOptions;

/* Gouraud shading, crease 30 degrees, no supersampling, default camera,
   no textures, display on with the automatic exposure. */
QR_API qr_RenderOptions qr_render_options_default(void);
/* Looks along +z at the centre of the elements' box, y up, from just far
   enough for the box's front to fill the view (README). */
QR_API qr_Camera qr_camera_default(const qr_Solution *sol, int width,
                                   int height, double fov);
/* The default camera of the command line: a view that looks into the
   scene (camera.c): of the six axis directions and their ten diagonals,
   each from outside the scene's box as qr_camera_default fits it, the one
   whose 32 x 32 rays see the most front faces (ties: the first, and the
   first is qr_camera_default's along +z); for a closed room, seen from
   outside only by its walls' backs, the best of the four horizontal views
   across it from near a wall. Known before the solve; builds a BVH of its own. */
QR_API qr_Camera qr_camera_scene(const qr_Scene *scene, int width, int height,
                                 double fov);
/* The same for a scene lit by the sky or the sun of o (NULL, or neither:
   as qr_camera_scene): the views that look up at it from below the sky's
   horizon (its sky_up, or +y) are left out, as what they see, the
   undersides, no light from outside reaches. */
QR_API qr_Camera qr_camera_scene_lit(const qr_Scene *scene, int width, int height,
                                     double fov, const qr_Outside *o);
/* Whether opt can be rendered, before any work: the size within
   QR_MAX_IMAGE and QR_MAX_SAMPLES, the camera not degenerate (each case
   its own message). QR_OK or QR_EINPUT. width 0 (the default camera) is
   always fine. */
QR_API int qr_render_check(const qr_RenderOptions *opt, qr_Error *err);
/* Draws sol's elements; with opt->scene, textured elements as the
   Gouraud-interpolated incident term E / pi times rho(x) = Kd T(u, v)
   plus Le(x), texels from the mip pyramid by the pixel's footprint. With
   display and aa > 1, (*out)->stops is the exposure the samples were
   clamped for: save with it. QR_OK and *out; QR_EINPUT (a size beyond
   QR_MAX_IMAGE, a degenerate camera, a scene that is not sol's) or
   QR_ENOMEM with *out NULL. Free with qr_image_free. */
QR_API int qr_render(qr_Image **out, const qr_Solution *sol,
                     const qr_RenderOptions *opt, qr_Error *err);
/* The final pass of [Kel96] figure 6 (trace.c): the scene ray traced over
   the solution sol of it, every pixel the mean of aa x aa camera rays
   (opt->camera must be given, width > 0). At each hit: the emission, the
   specular reflection traced (mirrors exactly, glossy lobes by a sample,
   to opt->trace_depth), and rho / pi times the irradiance: direct by
   shadow rays to the emitters, indirect by cosine-distributed gather rays
   reading the solution's L - Le where they land. The same bytes for any
   thread count. QR_OK and *out; QR_EINPUT (a camera, or a solution not of
   this scene, or a scene without light), QR_ENOMEM. */
QR_API int qr_render_trace(qr_Image **out, const qr_Solution *sol, const qr_Scene *scene,
                           const qr_RenderOptions *opt, qr_Error *err);
QR_API void qr_image_free(qr_Image *img);

/* The exposure in stops that maps the log-average luminance of the image's
   covered pixels to 0.18; 0 for an empty image. */
QR_API double qr_auto_exposure(const qr_Image *img);
/* .ppm: 8-bit sRGB of radiance * 2^stops; .pfm: linear floats, unscaled.
   Written to a temporary file and renamed, like the table. QR_OK, or
   QR_EIO / QR_ENOMEM with the message. */
QR_API int qr_image_save(const qr_Image *img, const char *path, double stops,
                         qr_Error *err);
/* Reads either format back: PFM as stored, PPM as code / 255 (sRGB values,
   not radiance). QR_OK and *out; QR_EIO, QR_EINPUT (not such a file) or
   QR_ENOMEM with *out NULL. Free with qr_image_free. */
QR_API int qr_image_load(qr_Image **out, const char *path, qr_Error *err);
/* The same from the len bytes at data; name is for messages. */
QR_API int qr_image_parse(qr_Image **out, const char *name,
                          const unsigned char *data, size_t len, qr_Error *err);

/* ---- Meshes a 3D viewer opens -------------------------------------------- */

enum { QR_MESH_PLY = 1, QR_MESH_GLTF = 2, QR_MESH_GLB = 3 };
/* The mesh format a file name asks for by its ending (.ply, .gltf, .glb),
   or 0. */
QR_API int qr_mesh_format(const char *path);
/* The exposure that maps the area-weighted log-average luminance of the
   elements' L to 0.18 (qr_auto_exposure's rule, on the solution). */
QR_API double qr_solution_exposure(const qr_Solution *sol);
/* Writes sol's elements as a mesh (docs/FORMATS.md, "Meshes"): binary PLY with
   8-bit sRGB vertex colours, or glTF 2.0 (.gltf with the data in a data
   URI, .glb binary) with COLOR_0; the colours are the rasterizer's vertex
   colours (opt's flat and crease) times 2^stops, clamped, and the radiance
   is kept beside them as floats. Written to a temporary file and renamed.
   QR_OK, or QR_EINPUT (not a mesh file name, a non-finite stops), QR_EIO
   or QR_ENOMEM with the message. */
QR_API int qr_mesh_save(const qr_Solution *sol, const char *path,
                        const qr_RenderOptions *opt, double stops,
                        qr_Error *err);

/* ---- Building blocks, exposed for tests and reuse ---------------------- */

/* The paper's scheduler ([Kel96] 3.1, docs/ALGORITHM.md section 4): path
   i in [begin, end) of range r gets ranges[r].reflections reflections.
   Returns the number of ranges written, or -1 if more than max would be
   needed (rho_bar too close to 1); *untraced is the count of lowest paths
   0 .. untraced-1 it never traces (docs/NUMERICS.md, "Departures"). */
typedef struct qr_Range {
    uint64_t begin, end;
    int reflections;
} qr_Range;
QR_API int qr_schedule(uint64_t n, double rho_bar, qr_Range *ranges, int max,
                       uint64_t *untraced);

/* phi_b(i), the radical inverse of i in base b (docs/ALGORITHM.md section
   3), correctly rounded to a double for 2 <= b < 65536 and i < 2^36. */
QR_API double qr_radical_inverse(uint32_t b, uint64_t i);

#ifdef __cplusplus
}
#endif

#endif /* QMCRAD_H */
