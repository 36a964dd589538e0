/* main.c - the qmcrad command: a thin layer over the API of qmcrad.h that
   reads options, prints progress and a summary to stderr, and writes the
   outputs. Exit status: 0 ok, 1 bad input (or a failed write), 2 bad usage. */
/* clock_gettime, sysconf, sigaction: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "qmcrad.h"
#include "cli.h"

static const char *usage_text =
    "usage: qmcrad [options] scene.obj\n"
    "       qmcrad diff [--tol X] [--alpha A | --sigma K] A.elements B.elements\n"
    "       qmcrad merge -o TABLE P1 P2 ... (partials of one solution: its table)\n"
    "       qmcrad trace --path I|A:B [-n N --seq ... --walk ...] scene.obj\n"
    "                    (path I, or paths A .. B-1, of an N-path solve, a\n"
    "                    JSON line a step; paths never traced are skipped)\n"
    "\n"
    "Solves the radiosity of a triangle scene by the quasi-random walk of\n"
    "A. Keller, \"Quasi-Monte Carlo Radiosity\" (1996), and writes the\n"
    "element table and a Gouraud-shaded picture. Scenes are OBJ with MTL,\n"
    "plain or gzipped; map_Kd and map_Ke textures (PNG, JPEG, TGA, PPM/PGM,\n"
    "PFM) modulate the walk's reflectance and emission and the picture.\n"
    "\n"
    "The walk:\n"
    "  -n N              paths to trace, 1 .. 2^36 (default 1e6; 1000000 and\n"
    "                    1e6 both work)\n"
    "  --seq NAME        halton-scrambled (default): Halton with random\n"
    "                    digit permutations drawn from the seed;\n"
    "                    halton: the paper's sequence exactly (with\n"
    "                    --walk paper, the paper's method);\n"
    "                    random: the same walk on drand48 numbers;\n"
    "                    halton-faure: Halton with Faure's permutations;\n"
    "                    halton-owen: with Owen's nested scramble;\n"
    "                    halton-skip, faure-skip: path i on vector i+1\n"
    "                    (docs/EXPERIMENTS.md compares them all)\n"
    "  --seed S          seed of halton-scrambled, halton-owen and random\n"
    "                    (default 0)\n"
    "  --walk NAME       absorb (default): a path goes on past a surface\n"
    "                    with that surface's reflectance, decided by its\n"
    "                    index, and converges wherever the physics does;\n"
    "                    paper: the paper's scheduler, every path's length\n"
    "                    fixed by rho_bar (light needing more reflections\n"
    "                    is lost, reported as truncated)\n"
    "  --no-specular     ignore Ks: the diffuse-only walk (by default a\n"
    "                    material with Ks reflects specularly too, a mirror\n"
    "                    with illum 3 or 5, else a glossy Phong lobe of Ns;\n"
    "                    [Kel96] 3.2; the table's L is the diffuse part)\n"
    "  --replicas R      R randomized solves (seeds S .. S+R-1, about N/R\n"
    "                    paths each, of a seeded sequence):\n"
    "                    their mean, and per element the standard error of\n"
    "                    L (the table becomes v2, with se_L columns)\n"
    "  --subdiv K        cut every triangle into K*K elements (default 1; with\n"
    "                    a picture and neither option, --max-edge is chosen:\n"
    "                    sqrt(800 A / N), A the scene's area, and printed)\n"
    "  --max-edge X      instead, cut each triangle until no element edge is\n"
    "                    longer than X scene units; 0: the triangles as they are\n"
    "  -j T              threads of the BVH build and the walk (default: the\n"
    "                    online CPUs; loading and writing the table use them\n"
    "                    all); the results are the same bytes for every T\n"
    "\n"
    "Light from outside the scene (emitters besides the faces with Ke):\n"
    "  --sky R,G,B       a sky of that radiance, uniform over the hemisphere\n"
    "                    about +y (a face under it, unshaded, gets E = pi L)\n"
    "  --sky-up X,Y,Z    the sky's pole instead of +y\n"
    "  --sun X,Y,Z       parallel light from that direction (toward the sun)\n"
    "  --sun-irradiance R,G,B  its irradiance on a face facing it (default\n"
    "                    1,1,1; E cos theta on a face at theta)\n"
    "  --sun-radius DEG  the sun a disk of that angular radius, 0 .. 45\n"
    "                    (default 0: parallel light, hard shadows)\n"
    "\n"
    ;
/* The rest of --help (a string of over 4095 bytes is past what C requires
   a compiler to take). */
static const char *usage_text2 =
    "Outputs:\n"
    "  --elements FILE   the element table ('-': stdout)\n"
    "                    (outputs are refused if they are an input; a\n"
    "                    link or a device is written through, in place)\n"
    "  -o FILE           the picture: 8-bit sRGB PPM, or linear, unscaled\n"
    "                    radiance as PFM if FILE ends in .pfm; or the solved\n"
    "                    mesh for a 3D viewer if it ends in .ply (binary PLY)\n"
    "                    or .gltf / .glb (glTF 2.0), vertex colours at the\n"
    "                    exposure and the radiance as floats\n"
    "  --paths A:B       trace only paths A .. B-1 of the N (a shard)\n"
    "  --partial FILE    the run's integer power sums, for qmcrad merge\n"
    "  --save-state FILE what a later run needs to continue this one: the\n"
    "                    partial and where each path stopped (88 bytes a\n"
    "                    path); kept also if the run is interrupted\n"
    "  --resume FILE     continue that state to -n N (default its own N:\n"
    "                    finish an interrupted run); the table is the direct\n"
    "                    N-path run's, byte for byte\n"
    "  --particles FILE  the particle cloud: every deposit (where, whence,\n"
    "                    power, path, reflection), 76 bytes each, in path\n"
    "                    order (traced again on one thread after the solve)\n"
    "  --preview-every K trace paths N-1 down to 0 and rewrite the picture\n"
    "                    every K paths (the paper's figure 5)\n"
    "\n"
    "The picture:\n"
    "  --size WxH        pixels (default 512x512), at most 16384 a side and\n"
    "                    2^26 samples with --aa\n"
    "  --eye X,Y,Z       camera position (default: in front of the scene,\n"
    "                    looking along +z, see docs/USAGE.md)\n"
    "  --at X,Y,Z        the point looked at (default: the scene's centre)\n"
    "  --up X,Y,Z        up direction (default 0,1,0)\n"
    "  --fov DEG         vertical field of view (default 40)\n"
    "  --exposure STOPS  scale radiance by 2^STOPS (default: automatic, the\n"
    "                    log-average luminance maps to 0.18)\n"
    "  --aa K            K*K samples per pixel (default 1); a PPM pixel is\n"
    "                    the mean of its samples as displayed (each clamped\n"
    "                    at the exposure's white), a PFM's of the radiance\n"
    "  --flat            show the raw element values, no Gouraud averaging\n"
    "  --crease DEG      do not average across normals further apart\n"
    "                    (default 30)\n"
    "  --render NAME     gouraud (default): the elements' radiosity, Gouraud-\n"
    "                    shaded (the paper's display); trace: the final pass\n"
    "                    of its figure 6, ray traced over the solution\n"
    "                    (emission, mirrors and glossy lobes traced, direct\n"
    "                    light by shadow rays, indirect gathered from L - Le)\n"
    "  --shadow S        with trace: shadow rays per sample (default 16)\n"
    "  --gather G        with trace: gather rays per sample (default 16)\n"
    "  --depth D         with trace: specular bounces traced (default 8)\n"
    "\n"
    "  -q                no progress, summary or warnings on stderr\n"
    "  --help            this text\n"
    "  --version         the version\n"
    "\n"
    "Exit status: 0 ok, 1 bad input or failed write, 2 bad usage (also an\n"
    "output that is an input, a picture that cannot be drawn).\n";

typedef struct Cli {
    qr_Options opt;
    qr_RenderOptions ropt;
    const char *scene, *elements, *image, *particles, *partial, *save_state;
    const char *resume;      /* --resume FILE: the state it continues */
    int have_paths;          /* -n was given */
    int have_mesh;           /* --subdiv or --max-edge was given */
    double auto_edge;        /* > 0: the automatic display mesh's --max-edge */
    const qr_Scene *loaded;  /* the scene, once read: its textures */
    qr_Camera view;          /* the default camera (qr_camera_scene), once
                                the scene is read, if a picture is asked for */
    int quiet, have_eye, have_at, have_up, have_exposure;
    double exposure;
    double start, last;      /* progress */
    double t_load, t_solve, t_table, t_picture;  /* the job's parts, seconds */
    int tty;
    const qrC_Ranks *ranks;  /* qmcrad-mpi's processes; NULL: one */
    int render_trace;        /* --render trace: the final pass (trace.c) */
    int have_sky_up, have_sun, have_sun_irradiance;
} Cli;

/* SIGINT and SIGTERM. During the walk they set interrupted, and the walk
   stops at its next block of paths. In the other stages, where nothing is
   being written (loading, building, rendering), they end the run at once
   with a line saying which stage stopped; outputs are written with both
   signals blocked, so that an interrupt never leaves a partial file. */
static volatile sig_atomic_t interrupted;
/* The stage a signal ends at once; NULL: it only sets interrupted (before
   the load, so that a signal pending at the start stops the walk at its
   first block, and during the walk). */
static const char *volatile stage;

static void on_signal(int sig)
{
    interrupted = sig;
    const char *s = stage;
    if (!s) return;
    /* Only async-signal-safe calls here: write and _exit. */
    static const char head[] = "qmcrad: interrupted by signal ";
    char digits[4] = {(char)('0' + sig / 10 % 10), (char)('0' + sig % 10), 0};
    const char *d = sig >= 10 ? digits : digits + 1;
    if (write(2, head, sizeof head - 1) < 0 || write(2, d, strlen(d)) < 0 ||
        write(2, " while ", 7) < 0 || write(2, s, strlen(s)) < 0) _exit(1);
    static const char tail[] = "; nothing more written\n";
    if (write(2, tail, sizeof tail - 1) < 0) _exit(1);
    _exit(1);
}

static void block_signals(int block)
{
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(block ? SIG_BLOCK : SIG_UNBLOCK, &set, NULL);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Stops a pass at its next block once a signal came, and says nothing. */
static int stop_on_signal(void *ud, uint64_t done, uint64_t total)
{
    (void)ud;
    (void)done;
    (void)total;
    return interrupted != 0;
}

static int on_progress(void *ud, uint64_t done, uint64_t total)
{
    Cli *p = ud;
    double t = now();
    stage = NULL;  /* the walk has begun: a signal stops it at a block */
    if (interrupted) return 1;
    /* On a terminal: a line redrawn 4 times a second; in a log: every 10 s. */
    if (p->quiet || t - p->last < (p->tty ? 0.25 : 10) || done == total) return 0;
    p->last = t;
    fprintf(stderr, "%sqmcrad: %5.1f%% of %llu paths, %.0f s%s",
            p->tty ? "\r" : "", 100.0 * (double)done / (double)total,
            (unsigned long long)total, t - p->start, p->tty ? "" : "\n");
    return 0;
}

static int usage_error(const char *fmt, const char *arg)
{
    fprintf(stderr, "qmcrad: ");
    fprintf(stderr, fmt, arg);
    fprintf(stderr, "\nTry 'qmcrad --help'.\n");
    return 2;
}

/* "1000000" or "1e6": a whole number. */
static int parse_count(const char *s, uint64_t *n)
{
    char *end;
    errno = 0;
    if (strspn(s, "0123456789") == strlen(s) && *s) {
        unsigned long long v = strtoull(s, &end, 10);
        if (errno) return -1;
        *n = v;
        return 0;
    }
    double x = strtod(s, &end);
    if (end == s || *end || !(x >= 0) || x > 1e19 || x != floor(x)) return -1;
    *n = (uint64_t)x;
    return 0;
}

static int parse_real(const char *s, double *x)
{
    char *end;
    *x = strtod(s, &end);
    return end == s || *end || !isfinite(*x) ? -1 : 0;
}

static int parse_vec(const char *s, double v[3])
{
    char *end;
    const char *p = s;
    for (int k = 0; k < 3; k++) {
        v[k] = strtod(p, &end);
        if (end == p || !isfinite(v[k])) return -1;
        if (k < 2 && *end != ',') return -1;
        p = end + (k < 2);
    }
    return *end ? -1 : 0;
}

/* The user's eye, at and up over the default camera's. */
static void camera_merge(const Cli *c, qr_RenderOptions *ro, const qr_Camera *def)
{
    if (!c->have_at) memcpy(ro->camera.at, def->at, sizeof def->at);
    if (!c->have_eye) memcpy(ro->camera.eye, def->eye, sizeof def->eye);
    if (!c->have_up) memcpy(ro->camera.up, def->up, sizeof def->up);
}

static int render_and_save(Cli *cli, const qr_Solution *sol, double *stops)
{
    qr_Error err;
    qr_Image *img;
    const char *was = stage;
    if (was) stage = "rendering the picture";
    qr_RenderOptions ro = cli->ropt;
    if (qr_mesh_format(cli->image)) {
        /* A mesh for a 3D viewer: no camera, the solution's own exposure. */
        *stops = cli->have_exposure ? cli->exposure : qr_solution_exposure(sol);
        block_signals(1);
        int rc = qr_mesh_save(sol, cli->image, &ro, *stops, &err);
        block_signals(0);
        stage = was;
        if (rc != QR_OK) fprintf(stderr, "%s\n", err.message);
        return rc;
    }
    camera_merge(cli, &ro, &cli->view);
    /* Textures modulate the picture; a PPM averages what the display shows
       (each sample clamped at the exposure's white), a PFM radiance. */
    size_t n = strlen(cli->image);
    ro.scene = cli->loaded;
    ro.display = !(n >= 4 && !strcmp(cli->image + n - 4, ".pfm"));
    ro.have_exposure = cli->have_exposure;
    ro.exposure = cli->exposure;
    ro.threads = cli->opt.threads;
    ro.walk = &cli->opt;  /* the solve's cloud: the shadow rays' importance */
    if ((cli->render_trace ? qr_render_trace(&img, sol, cli->loaded, &ro, &err)
                           : qr_render(&img, sol, &ro, &err)) != QR_OK) {
        fprintf(stderr, "qmcrad: %s\n", err.message);
        stage = was;
        return QR_EINPUT;
    }
    *stops = img->display ? img->stops
           : cli->have_exposure ? cli->exposure : qr_auto_exposure(img);
    if (cli->render_trace && !cli->quiet) {
        double all = (double)(img->rays[0] + img->rays[1] + img->rays[2]);
        fprintf(stderr, "qmcrad: final pass: %.0f rays (%.0f%% camera and specular, %.0f%% "
                "shadow, %.0f%% gather) in %.2f s, %.2f Mrays/s\n", all,
                100 * (double)img->rays[0] / all, 100 * (double)img->rays[1] / all,
                100 * (double)img->rays[2] / all, img->seconds,
                img->seconds > 0 ? all / img->seconds / 1e6 : 0.0);
    }
    block_signals(1);
    int rc = qr_image_save(img, cli->image, *stops, &err);
    block_signals(0);
    stage = was;
    if (rc != QR_OK) fprintf(stderr, "%s\n", err.message);
    qr_image_free(img);
    return rc;
}

static int on_preview(void *ud, const qr_Solution *partial, uint64_t remaining)
{
    Cli *cli = ud;
    double stops;
    if (remaining == 0) return 0;  /* the final picture is written by main */
    return render_and_save(cli, partial, &stops);
}

/* ---- Options: one handler each, found by name in the table below ---- */

static int set_paths(Cli *c, const char *v)
{
    c->have_paths = 1;
    if (parse_count(v, &c->opt.paths) || c->opt.paths < 1 ||
        c->opt.paths > QR_MAX_PATHS)
        return usage_error("-n: '%s' is not a whole number of paths in "
                           "1 .. 2^36", v);
    return 0;
}

static int set_elements(Cli *c, const char *v)
{
    c->elements = v;
    return 0;
}

static int set_image(Cli *c, const char *v)
{
    c->image = v;
    return 0;
}

static int set_sequence(Cli *c, const char *v)
{
    if (qr_sequence_parse(v, &c->opt.sequence))
        return usage_error("--seq: unknown sequence '%s' (halton-scrambled, "
                           "halton, random, halton-faure, halton-owen, "
                           "halton-skip or faure-skip)", v);
    return 0;
}

static int set_walk(Cli *c, const char *v)
{
    if (qr_walk_parse(v, &c->opt.walk))
        return usage_error("--walk: unknown walk '%s' (absorb or paper)", v);
    return 0;
}

static int set_seed(Cli *c, const char *v)
{
    if (parse_count(v, &c->opt.seed))
        return usage_error("--seed: '%s' is not a whole number", v);
    return 0;
}

/* A whole number in 1 .. max to *dst, or the usage error of option. */
static int set_small(const char *option, const char *v, int max, int *dst)
{
    uint64_t n;
    if (parse_count(v, &n) || n < 1 || n > (uint64_t)max) {
        fprintf(stderr, "qmcrad: %s: '%s' is not in 1 .. %d\n"
                        "Try 'qmcrad --help'.\n", option, v, max);
        return 2;
    }
    *dst = (int)n;
    return 0;
}

static int set_replicas(Cli *c, const char *v)
{
    return set_small("--replicas", v, 1024, &c->opt.replicas);
}

static int set_subdiv(Cli *c, const char *v)
{
    c->have_mesh = 1;
    return set_small("--subdiv", v, 4096, &c->opt.subdiv);
}

/* --max-edge X; 0: the triangles as they are (no automatic display mesh). */
static int set_max_edge(Cli *c, const char *v)
{
    c->have_mesh = 1;
    if (parse_real(v, &c->opt.max_edge) || !(c->opt.max_edge >= 0))
        return usage_error("--max-edge: '%s' is not a length >= 0", v);
    return 0;
}

static int set_threads(Cli *c, const char *v)
{
    return set_small("-j", v, 64, &c->opt.threads);
}

static int set_preview(Cli *c, const char *v)
{
    if (parse_count(v, &c->opt.preview_every) || c->opt.preview_every < 1)
        return usage_error("--preview-every: '%s' is not a positive number "
                           "of paths", v);
    return 0;
}

/* Digits only, at most max: no sign, no overflow, no wrap. */
static int parse_side(const char *s, const char *end, long max, int *v)
{
    long x = 0;
    if (s == end) return -1;
    for (; s < end; s++) {
        if (*s < '0' || *s > '9') return -1;
        x = x * 10 + (*s - '0');
        if (x > max) return -1;
    }
    *v = (int)x;
    return 0;
}

static int set_size(Cli *c, const char *v)
{
    const char *x = strchr(v, 'x');
    int w, h;
    if (!x || parse_side(v, x, QR_MAX_IMAGE, &w) ||
        parse_side(x + 1, x + strlen(x), QR_MAX_IMAGE, &h) || w < 1 || h < 1) {
        fprintf(stderr, "qmcrad: --size: '%s' is not WxH in 1 .. %d\n"
                        "Try 'qmcrad --help'.\n", v, QR_MAX_IMAGE);
        return 2;
    }
    c->ropt.camera.width = w;
    c->ropt.camera.height = h;
    return 0;
}

static int set_vec(const char *v, double dst[3], int *have)
{
    if (parse_vec(v, dst)) return usage_error("'%s' is not three numbers x,y,z", v);
    *have = 1;
    return 0;
}

static int set_eye(Cli *c, const char *v)
{
    return set_vec(v, c->ropt.camera.eye, &c->have_eye);
}

static int set_at(Cli *c, const char *v)
{
    return set_vec(v, c->ropt.camera.at, &c->have_at);
}

static int set_up(Cli *c, const char *v)
{
    return set_vec(v, c->ropt.camera.up, &c->have_up);
}

static int set_fov(Cli *c, const char *v)
{
    double x;
    if (parse_real(v, &x) || !(x > 0 && x < 180))
        return usage_error("--fov: '%s' is not in (0, 180)", v);
    c->ropt.camera.fov = x;
    return 0;
}

static int set_exposure(Cli *c, const char *v)
{
    if (parse_real(v, &c->exposure) || fabs(c->exposure) > 1000)
        return usage_error("--exposure: '%s' is not a number of stops", v);
    c->have_exposure = 1;
    return 0;
}

static int set_aa(Cli *c, const char *v)
{
    return set_small("--aa", v, 16, &c->ropt.aa);
}

static int set_crease(Cli *c, const char *v)
{
    if (parse_real(v, &c->ropt.crease) || c->ropt.crease < 0 ||
        c->ropt.crease > 180)
        return usage_error("--crease: '%s' is not in 0 .. 180", v);
    return 0;
}

static int set_render(Cli *c, const char *v)
{
    if (strcmp(v, "gouraud") && strcmp(v, "trace"))
        return usage_error("--render: '%s' is not gouraud or trace", v);
    c->render_trace = !strcmp(v, "trace");
    return 0;
}

static int set_shadow(Cli *c, const char *v)
{
    return set_small("--shadow", v, 4096, &c->ropt.shadow_rays);
}

static int set_gather(Cli *c, const char *v)
{
    return set_small("--gather", v, 4096, &c->ropt.gather_rays);
}

static int set_depth(Cli *c, const char *v)
{
    return set_small("--depth", v, 64, &c->ropt.trace_depth);
}

static int set_quiet(Cli *c, const char *v)
{
    (void)v;
    c->quiet = 1;
    return 0;
}

static int set_flat(Cli *c, const char *v)
{
    (void)v;
    c->ropt.flat = 1;
    return 0;
}

static int set_partial(Cli *c, const char *v)
{
    c->partial = v;
    return 0;
}

/* --paths A:B: only paths A .. B-1 of the N (a shard). */
static int set_paths_range(Cli *c, const char *v)
{
    char *e;
    errno = 0;
    unsigned long long a = strtoull(v, &e, 10), b;
    if (e == v || *e != ':' || v[0] == '-') goto bad;
    const char *w = e + 1;
    b = strtoull(w, &e, 10);
    if (e == w || *e || w[0] == '-' || errno || a >= b) goto bad;
    c->opt.shard_begin = a;
    c->opt.shard_end = b;
    return 0;
bad:
    return usage_error("--paths: '%s' is not A:B with A < B (paths A .. B-1)", v);
}

static int set_save_state(Cli *c, const char *v)
{
    c->save_state = v;
    c->opt.keep_stops = 1;
    return 0;
}

static int set_resume(Cli *c, const char *v)
{
    c->resume = v;
    return 0;
}

static int set_particles(Cli *c, const char *v)
{
    c->particles = v;
    return 0;
}

/* --sky R,G,B and --sun-irradiance R,G,B: a colour of finite numbers >= 0. */
static int set_colour(const char *name, const char *v, double dst[3])
{
    char msg[200];
    if (!parse_vec(v, dst) && dst[0] >= 0 && dst[1] >= 0 && dst[2] >= 0) return 0;
    snprintf(msg, sizeof msg, "%s: '%.80s' is not three numbers >= 0, R,G,B", name, v);
    return usage_error("%s", msg);
}

/* --sky-up and --sun: a direction, any length but 0. */
static int set_direction(const char *name, const char *v, double dst[3])
{
    char msg[200];
    if (!parse_vec(v, dst) && (dst[0] != 0 || dst[1] != 0 || dst[2] != 0)) return 0;
    snprintf(msg, sizeof msg, "%s: '%.80s' is not a direction x,y,z (not 0,0,0)", name, v);
    return usage_error("%s", msg);
}

static int set_sky(Cli *c, const char *v)
{
    return set_colour("--sky", v, c->opt.outside.sky);
}

static int set_sky_up(Cli *c, const char *v)
{
    c->have_sky_up = 1;
    return set_direction("--sky-up", v, c->opt.outside.sky_up);
}

static int set_sun(Cli *c, const char *v)
{
    c->have_sun = 1;
    return set_direction("--sun", v, c->opt.outside.sun_dir);
}

static int set_sun_irradiance(Cli *c, const char *v)
{
    c->have_sun_irradiance = 1;
    return set_colour("--sun-irradiance", v, c->opt.outside.sun);
}

static int set_sun_radius(Cli *c, const char *v)
{
    double x;
    if (parse_real(v, &x) || !(x >= 0 && x <= 45))
        return usage_error("--sun-radius: '%s' is not an angle of 0 .. 45 degrees", v);
    c->opt.outside.sun_radius = x;
    return 0;
}

static int set_no_specular(Cli *c, const char *v)
{
    (void)v;
    c->opt.no_specular = 1;
    return 0;
}

/* --help and --version answer at once and end the run (status 0). */
static int show_help(Cli *c, const char *v)
{
    (void)c;
    (void)v;
    fputs(usage_text, stdout);
    fputs(usage_text2, stdout);
    return -1;
}

static int show_version(Cli *c, const char *v)
{
    (void)c;
    (void)v;
    printf("qmcrad %s\n", QR_VERSION);
    return -1;
}

typedef struct Option {
    const char *name;
    int takes_value;
    int (*set)(Cli *c, const char *value);  /* 0, 2 (usage), -1 (done) */
} Option;

static const Option options[] = {
    {"-n", 1, set_paths},           {"--seq", 1, set_sequence},
    {"--seed", 1, set_seed},        {"--subdiv", 1, set_subdiv},
    {"--walk", 1, set_walk},        {"--no-specular", 0, set_no_specular},
    {"--sky", 1, set_sky},          {"--sky-up", 1, set_sky_up},
    {"--sun", 1, set_sun},          {"--sun-irradiance", 1, set_sun_irradiance},
    {"--sun-radius", 1, set_sun_radius},
    {"--replicas", 1, set_replicas},
    {"--max-edge", 1, set_max_edge}, {"-j", 1, set_threads},
    {"--elements", 1, set_elements}, {"-o", 1, set_image},
    {"--particles", 1, set_particles}, {"--partial", 1, set_partial},
    {"--paths", 1, set_paths_range}, {"--save-state", 1, set_save_state},
    {"--resume", 1, set_resume},
    {"--preview-every", 1, set_preview}, {"--size", 1, set_size},
    {"--eye", 1, set_eye},          {"--at", 1, set_at},
    {"--up", 1, set_up},            {"--fov", 1, set_fov},
    {"--exposure", 1, set_exposure}, {"--aa", 1, set_aa},
    {"--crease", 1, set_crease},    {"--flat", 0, set_flat},
    {"--render", 1, set_render},    {"--shadow", 1, set_shadow},
    {"--gather", 1, set_gather},    {"--depth", 1, set_depth},
    {"-q", 0, set_quiet},           {"--help", 0, show_help},
    {"-h", 0, show_help},           {"--version", 0, show_version},
};

static int parse_contradictions(const Cli *c);

/* 0 to run, 2 for a usage error, -1 when --help or --version answered. */
static int parse_args(Cli *c, int argc, char **argv)
{
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (a[0] != '-' || !a[1]) {  /* "-" alone is a file name */
            if (c->scene)
                return usage_error("one scene only ('%s' is the second)", a);
            c->scene = a;
            continue;
        }
        const Option *o = NULL;
        for (size_t k = 0; k < sizeof options / sizeof *options; k++)
            if (!strcmp(a, options[k].name)) o = &options[k];
        if (!o) return usage_error("unknown option '%s'", a);
        if (o->takes_value && i + 1 >= argc)
            return usage_error("%s needs a value", a);
        int rc = o->set(c, o->takes_value ? argv[++i] : NULL);
        if (rc) return rc;
    }
    if (!c->scene) return usage_error("%s", "no scene given");
    if (c->have_sun && !c->have_sun_irradiance)  /* the default sun */
        for (int k = 0; k < 3; k++) c->opt.outside.sun[k] = 1;
    if (c->opt.replicas >= 2 && !qr_sequence_seeded(c->opt.sequence))
        return usage_error("--replicas needs a randomized --seq (halton-"
                           "scrambled, halton-owen or random), not %s",
                           qr_sequence_name(c->opt.sequence));
    if (c->opt.replicas >= 2 && c->opt.preview_every)
        return usage_error("%s", "--replicas does not go with --preview-every");
    if (!c->scene[0] || (c->image && !c->image[0]) ||
        (c->elements && !c->elements[0]))
        return usage_error("%s", "an empty file name");
    if ((c->resume || c->save_state) && c->opt.replicas >= 2)
        return usage_error("%s", "--replicas does not go with --save-state or --resume");
    if (c->resume && c->opt.shard_end)
        return usage_error("%s", "--resume continues the state's own paths: no --paths");
    if ((c->resume && !c->resume[0]) || (c->save_state && !c->save_state[0]) ||
        (c->partial && !c->partial[0]) || (c->particles && !c->particles[0]))
        return usage_error("%s", "an empty file name");
    if (c->opt.preview_every && !c->image)
        return usage_error("%s", "--preview-every needs -o FILE");
    return parse_contradictions(c);
}

/* The options that contradict each other, found before any work: 2 and
   the message, or 0. */
static int parse_contradictions(const Cli *c)
{
    char msg[200];
    if (c->opt.shard_end > c->opt.paths) {
        snprintf(msg, sizeof msg, "--paths %llu:%llu is not inside the -n %llu paths "
                 "(0 .. %llu)", (unsigned long long)c->opt.shard_begin,
                 (unsigned long long)c->opt.shard_end, (unsigned long long)c->opt.paths,
                 (unsigned long long)c->opt.paths - 1);
        return usage_error("%s", msg);
    }
    if (c->opt.replicas >= 2 && (uint64_t)c->opt.replicas > c->opt.paths) {
        snprintf(msg, sizeof msg, "--replicas %d is more than the -n %llu paths",
                 c->opt.replicas, (unsigned long long)c->opt.paths);
        return usage_error("%s", msg);
    }
    if (c->opt.replicas >= 2 && (c->opt.shard_end || c->partial))
        return usage_error("%s", "--replicas does not go with --paths or --partial "
                           "(a mean of replicas keeps no integer sums)");
    if (c->have_sun_irradiance && !c->have_sun)
        return usage_error("%s", "--sun-irradiance needs --sun X,Y,Z, the direction toward the sun");
    if (c->opt.outside.sun_radius > 0 && !c->have_sun)
        return usage_error("%s", "--sun-radius needs --sun X,Y,Z");
    const double *sky = c->opt.outside.sky;
    if (c->have_sky_up && sky[0] == 0 && sky[1] == 0 && sky[2] == 0)
        return usage_error("%s", "--sky-up needs --sky R,G,B");
    if (c->render_trace && (!c->image || qr_mesh_format(c->image)))
        return usage_error("%s", "--render trace draws a picture: -o FILE.ppm or .pfm");
    if (c->image && c->elements && !strcmp(c->image, "-") &&
        !strcmp(c->elements, "-"))
        return usage_error("%s", "-o - and --elements - would both write to "
                           "standard output");
    return 0;
}

/* ---- Outputs, checked before any work ---------------------------------- */

/* The folder of path, up to its last '/' ("." if none): from malloc, or
   NULL. */
static char *folder_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    size_t n = slash ? (size_t)(slash - path) + 1 : 1;
    char *d = malloc(n + 1);
    if (d) {
        memcpy(d, slash ? path : ".", n);
        d[n] = 0;
    }
    return d;
}

/* Whether a and b name one file: the same device and inode where both
   exist; where neither does, the same name in the same folder. Character
   devices (/dev/null, a terminal) may take several outputs. */
static int same_file(const char *a, const char *b)
{
    struct stat sa, sb;
    int ea = stat(a, &sa) == 0, eb = stat(b, &sb) == 0;
    if (ea && eb)
        return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino &&
               !S_ISCHR(sa.st_mode);
    if (ea || eb) return 0;
    const char *na = strrchr(a, '/'), *nb = strrchr(b, '/');
    const char *ba = na ? na + 1 : a, *bb = nb ? nb + 1 : b;
    if (strcmp(ba, bb)) return 0;
    char *da = folder_of(a), *db = folder_of(b);
    int same = da && db && stat(da, &sa) == 0 && stat(db, &sb) == 0 &&
               sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
    free(da);
    free(db);
    return same;
}

/* 2 (usage) if an output is one of the inputs or the other output. */
static int outputs_distinct(const Cli *c, const char *const *inputs, size_t n)
{
    const char *out[5] = {c->elements, c->image, c->particles, c->partial, c->save_state};
    static const char *const flag[5] = {"--elements", "-o", "--particles", "--partial",
                                        "--save-state"};
    for (int k = 0; k < 5; k++) {
        if (!out[k] || !strcmp(out[k], "-")) continue;
        /* The state a run continues may be replaced by the one it saves:
           it is read whole first, and the new one is renamed into place. */
        for (size_t i = 0; i < n; i++)
            if (same_file(out[k], inputs[i]) && !(k == 4 && inputs[i] == c->resume)) {
                fprintf(stderr, "qmcrad: the output '%s' is the input '%s'; "
                        "refused\n", out[k], inputs[i]);
                return 2;
            }
    }
    for (int a = 0; a < 5; a++)
        for (int b = a + 1; b < 5; b++)
            if (out[a] && out[b] && (strcmp(out[a], "-") ? same_file(out[a], out[b])
                                                         : !strcmp(out[b], "-"))) {
                if (!strcmp(out[a], "-"))
                    fprintf(stderr, "qmcrad: %s - and %s - would both write to "
                            "standard output\n", flag[b], flag[a]);
                else
                    fprintf(stderr, "qmcrad: %s '%s' and %s '%s' are the same "
                            "file\n", flag[a], out[a], flag[b], out[b]);
                return 2;
            }
    return 0;
}

/* 1 if an output could not be written: a folder, a folder that does not
   exist or is not writable, a link or device that is not writable. */
static int outputs_writable(const Cli *c)
{
    const char *out[5] = {c->elements, c->image, c->particles, c->partial, c->save_state};
    for (int k = 0; k < 5; k++) {
        const char *p = out[k];
        struct stat st;
        if (!p || !strcmp(p, "-")) continue;
        int e = 0, exists = lstat(p, &st) == 0;
        if (exists && S_ISDIR(st.st_mode)) {
            e = EISDIR;
        } else if (exists && (S_ISLNK(st.st_mode) || !S_ISREG(st.st_mode))) {
            if (access(p, W_OK) != 0) e = errno;
        } else {
            char *dir = folder_of(p);
            if (!dir) e = ENOMEM;
            else if (stat(dir, &st) != 0) e = errno;
            else if (!S_ISDIR(st.st_mode)) e = ENOTDIR;
            else if (access(dir, W_OK | X_OK) != 0) e = errno;
            free(dir);
        }
        if (e) {
            fprintf(stderr, "%s: cannot write: %s\n", p, strerror(e));
            return 1;
        }
    }
    return 0;
}

/* The automatic display mesh (docs/USAGE.md, "Shadows without flags"): where a
   picture is asked for and neither --subdiv nor --max-edge is given, the
   longest element edge m = sqrt(800 A / N), A the scene's area, so that
   elements of about m^2 / 4 get 200 deposits each even at one hit a path
   (an element's error is about 0.37 / sqrt(deposits), measured on
   scenes/box-plus-z.obj: 2.6 % at 200, where 50 leave a visible mottle);
   at most 2^21 elements. Not for shards and continuations, whose elements
   must be the same in every run. */
static void auto_mesh(Cli *c, const qr_Scene *s)
{
    if (!c->image || c->have_mesh || c->resume || c->save_state || c->partial ||
        c->opt.shard_end || c->opt.replicas >= 2)
        return;
    double area = 0;
    for (size_t t = 0; t < s->ntriangles; t++) {
        const double *a = s->vertices[s->triangles[t].v[0]],
                     *b = s->vertices[s->triangles[t].v[1]],
                     *d = s->vertices[s->triangles[t].v[2]];
        double u[3], w[3];
        for (int k = 0; k < 3; k++) {
            u[k] = b[k] - a[k];
            w[k] = d[k] - a[k];
        }
        double x = u[1] * w[2] - u[2] * w[1], y = u[2] * w[0] - u[0] * w[2],
               z = u[0] * w[1] - u[1] * w[0];
        area += sqrt(x * x + y * y + z * z) / 2;
    }
    double m = sqrt(800 * area / (double)c->opt.paths);
    m = fmax(m, sqrt(4 * area / (double)(1 << 21)));
    if (!(m > 0) || !isfinite(m)) return;
    c->opt.max_edge = m;
    c->auto_edge = m;
}

/* 2 if the picture asked for could not be drawn: its size, its camera. */
static int picture_possible(Cli *c, const qr_Scene *scene)
{
    if (!c->image || qr_mesh_format(c->image)) return 0;
    qr_RenderOptions ro = c->ropt;
    if (!c->have_eye || !c->have_at) {  /* it casts rays: only if needed */
        c->view = qr_camera_scene_lit(scene, ro.camera.width, ro.camera.height, ro.camera.fov,
                                      &c->opt.outside);
    } else {
        memset(&c->view, 0, sizeof c->view);
        c->view.up[1] = 1;  /* y up, as the chosen views but those along y */
    }
    camera_merge(c, &ro, &c->view);
    qr_Error err;
    if (qr_render_check(&ro, &err) == QR_OK) return 0;
    fprintf(stderr, "qmcrad: %s\n", err.message);
    return 2;
}

static void print_warnings(const char *w)
{
    while (w && *w) {
        const char *nl = strchr(w, '\n');
        fprintf(stderr, "qmcrad: warning: %.*s\n", (int)(nl - w), w);
        w = nl + 1;
    }
}

static void print_summary(const Cli *c, const qr_Scene *scene,
                          const qr_Solution *sol, double seconds)
{
    char ranks[40] = "";
    if (c->ranks) snprintf(ranks, sizeof ranks, "%d ranks of ", c->ranks->size);
    fprintf(stderr, "qmcrad: %s: %zu triangles, %zu elements, %s%d threads, "
                    "BVH %.3f s\n", c->scene, scene->ntriangles, sol->nelements,
            ranks, sol->threads, sol->build_seconds);
    fprintf(stderr,
            "qmcrad: %llu paths (%s, %s walk), %llu rays (%.2f a path, at "
            "most %d reflections), rho_bar %.4f, %.2f s tracing (%.2f s in "
            "all), %.2f Mrays/s\n",
            (unsigned long long)sol->paths, qr_sequence_name(sol->sequence),
            qr_walk_name(sol->walk), (unsigned long long)sol->rays,
            (double)sol->rays / (double)sol->paths, sol->max_reflections,
            sol->rho_bar, sol->trace_seconds, seconds,
            sol->trace_seconds > 0 ? (double)sol->rays / sol->trace_seconds / 1e6
                                   : 0.0);
    double all = sol->emitted[0] + sol->emitted[1] + sol->emitted[2];
    double esc = (sol->escaped[0] + sol->escaped[1] + sol->escaped[2]) / all;
    double cut = 0;  /* the largest channel's fraction */
    for (int k = 0; k < 3; k++)
        if (sol->emitted[k] > 0) cut = fmax(cut, sol->truncated[k] / sol->emitted[k]);
    fprintf(stderr, "qmcrad: of the emitted power, %.2f%% escaped the scene "
                    "and %.3g%% was truncated\n", 100 * esc, 100 * cut);
    if (cut > 1e-3)
        fprintf(stderr, "qmcrad: warning: the walk left out %.3g%% of the "
                        "emitted power (light that needs more reflections "
                        "than it made)%s\n", 100 * cut,
                sol->walk == QR_WALK_PAPER ? "; --walk absorb does not stop "
                                             "at the scheduler's end" : "");
    /* Heavy tails (docs/NUMERICS.md, "The truncated power"): the deepest
       reflections' squared power can grow by growth a reflection over the
       paper walk's log N / log(1 / rho_bar) of them, so the error falls
       like N^-(1 - beta) / 2 at worst, beta = log growth / log(1/rho_bar).
       Warned of when that is N^-1/4 or slower. */
    double beta = sol->growth > 1 && sol->rho_bar > 0 && sol->rho_bar < 1
                      ? log(sol->growth) / log(1 / sol->rho_bar) : 0;
    if (beta >= 0.5)
        fprintf(stderr, "qmcrad: warning: heavy-tailed: on the brightest "
                        "surface a reflection multiplies a path's expected "
                        "squared power by %.3g, so the error may fall as "
                        "slowly as N^-%.2f%s\n", sol->growth,
                fmax(0, (1 - beta) / 2),
                sol->walk == QR_WALK_PAPER ? "; --walk absorb keeps powers "
                                             "bounded" : "");
    if (sol->untraced)
        fprintf(stderr, "qmcrad: the scheduler left paths 0..%llu untraced "
                        "(docs/NUMERICS.md, Departures)\n",
                (unsigned long long)sol->untraced - 1);
    /* The job's parts: the solve is the BVH, the walk and its set-up (the
       walk's tables, the element means, the rows). */
    double setup = fmax(0, c->t_solve - sol->build_seconds - sol->trace_seconds);
    fprintf(stderr, "qmcrad: the job: load %.2f s, BVH %.2f s, set-up %.2f s, walk "
                    "%.2f s, table %.2f s, picture %.2f s; the walk %.0f%% of %.2f s\n",
            c->t_load, sol->build_seconds, setup, sol->trace_seconds, c->t_table,
            c->t_picture, seconds > 0 ? 100 * sol->trace_seconds / seconds : 0.0, seconds);
}

static void catch_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    block_signals(0);  /* a signal pending since before the start counts too */
}

/* Solves the loaded scene with progress (and previews); 0 or 1. */
static int solve(Cli *c, const qr_Scene *scene, qr_Solution **sol)
{
    qr_Error err;
    c->start = c->last = now();
    c->tty = isatty(2);
    c->opt.progress = on_progress;  /* also when quiet: it answers interrupts */
    c->opt.progress_ud = c;
    if (c->opt.preview_every) {
        c->opt.preview = on_preview;
        c->opt.preview_ud = c;
    }
    qr_Solution *state = NULL;
    if (c->resume) {
        stage = "reading the state";
        if (qr_partial_load(&state, c->resume, &err) != QR_OK) {
            fprintf(stderr, "%s\n", err.message);
            return 1;
        }
        if (!c->have_paths) c->opt.paths = state->paths;  /* finish it */
    }
    /* Signals stop the walk at its next block (on_progress). */
    stage = "building the BVH";
    int rc = state ? qr_resume(sol, scene, &c->opt, state, &err)
                   : qr_solve(sol, scene, &c->opt, &err);
    qr_solution_free(state);
    if (c->tty && !c->quiet && now() - c->start >= 0.25)
        fprintf(stderr, "\r%60s\r", "");
    if (rc == QR_ESTOPPED && *sol && c->save_state) {
        /* The state of what was traced, to resume: kept even now. */
        stage = "writing the state";
        block_signals(1);
        qr_Error werr;
        int wrc = qr_partial_save(*sol, c->save_state, &werr);
        block_signals(0);
        if (wrc != QR_OK)
            fprintf(stderr, "%s\n", werr.message);
        else
            fprintf(stderr, "qmcrad: %s%s; the state %s keeps what was traced: "
                    "continue with --resume %s\n", interrupted ? "interrupted: " : "",
                    err.message, c->save_state, c->save_state);
        qr_solution_free(*sol);
        *sol = NULL;
    } else if (rc == QR_ESTOPPED && interrupted) {
        fprintf(stderr, "qmcrad: interrupted by signal %d: %s; no table or "
                        "picture written%s\n", (int)interrupted, err.message,
                c->opt.preview_every ? " (the last preview stays)" : "");
    } else if (rc != QR_OK) {
        fprintf(stderr, "%s%s%s\n", c->resume && rc == QR_EINPUT ? c->resume : "",
                c->resume && rc == QR_EINPUT ? ": " : "", err.message);
    }
    return rc == QR_OK ? 0 : 1;
}

/* The table, then the picture, each with the signals blocked; 0 or 1. */
static int write_outputs(Cli *c, const qr_Solution *sol, double *stops)
{
    qr_Error err;
    block_signals(1);
    double t = now();
    int rc = c->elements ? qr_solution_save(sol, c->elements, &err) : QR_OK;
    c->t_table = now() - t;
    block_signals(0);
    if (rc != QR_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    t = now();
    if (c->image && render_and_save(c, sol, stops) != QR_OK) return 1;
    c->t_picture = now() - t;
    const char *partials[2] = {c->partial, c->save_state};
    for (int k = 0; k < 2; k++) {
        if (!partials[k]) continue;
        block_signals(1);
        rc = qr_partial_save(sol, partials[k], &err);
        block_signals(0);
        if (rc != QR_OK) {
            fprintf(stderr, "%s\n", err.message);
            return 1;
        }
    }
    if (c->particles) {
        /* The cloud is traced again, in path order: it can take a while, so
           a signal stops it at a block of paths (the file not kept). */
        qr_Options po = c->opt;
        po.progress = stop_on_signal;
        po.progress_ud = NULL;
        double t0 = now();
        const char *was = stage;
        stage = NULL;  /* a signal now only asks the pass to stop */
        rc = qr_particles_save(c->loaded, &po, c->particles, &err);
        stage = was;
        if (rc != QR_OK) {
            if (interrupted)
                fprintf(stderr, "qmcrad: interrupted by signal %d while writing the "
                        "particle cloud; it was not written (the table and the "
                        "picture were)\n", (int)interrupted);
            else
                fprintf(stderr, "%s\n", err.message);
            return 1;
        }
        if (!c->quiet)
            fprintf(stderr, "qmcrad: wrote the particle cloud %s in %.2f s\n",
                    c->particles, now() - t0);
    }
    if (interrupted) {
        fprintf(stderr, "qmcrad: interrupted by signal %d after the outputs "
                        "were written complete\n", (int)interrupted);
        return 1;
    }
    return 0;
}

/* ---- qmcrad diff ---------------------------------------------------------- */

static const char *diff_usage =
    "usage: qmcrad diff [--tol X] [--alpha A | --sigma K] A.elements B.elements\n"
    "\n"
    "Compares two element tables of one scene, B the reference: the\n"
    "area-weighted relative L1 and RMS of the radiance L over every element\n"
    "and channel, and the largest relative error with its element and\n"
    "channel. Tables may be gzipped.\n"
    "\n"
    "Where either table has error bars (--replicas, table v2), each value is\n"
    "tested: t = (L_A - L_B) over the combined standard error, on Student's\n"
    "t with Welch-Satterthwaite degrees of freedom from the replica counts,\n"
    "and so are the area-weighted totals sum A L (where both tables give\n"
    "their se). The table is decided by Holm's step-down over all of them at\n"
    "--alpha A (default 0.01): two independent correct runs are called\n"
    "different at most a fraction A of the time, whatever the element count.\n"
    "It prints the counts beyond 2, 3 and 4 standard errors beside those\n"
    "expected if the tables agree, the smallest adjusted p-value and where.\n"
    "Values with no error bar on a replicated side (no replica hit them) are\n"
    "counted, not tested.\n"
    "  --sigma K   decide instead by a plain cut: differ if any |t| > K (with\n"
    "              thousands of values, a fixed K raises false alarms)\n"
    "\n"
    "Exit status: 0 if they agree (with error bars: as above; without: the\n"
    "L1 norm at most X, default 0.01), 1 if not, 2 for bad usage or tables\n"
    "that do not describe the same elements.\n";

/* qmcrad merge -o TABLE P1 P2 ...: the table of the solution the partials
   are of; 0, 1 (a bad partial, a gap or overlap, a failed write) or 2. */
static int run_merge(int argc, char **argv)
{
    const char *outp = NULL;
    int first = 2;
    if (argc >= 4 && !strcmp(argv[2], "-o")) {
        outp = argv[3];
        first = 4;
    }
    if (!outp || first >= argc) {
        fprintf(stderr, "usage: qmcrad merge -o TABLE P1 P2 ... (the partials "
                        "written by --paths A:B --partial P)\n");
        return 2;
    }
    for (int k = first; k < argc; k++)
        if (strcmp(outp, "-") && same_file(outp, argv[k])) {
            fprintf(stderr, "qmcrad: the output '%s' is the input '%s'; refused\n",
                    outp, argv[k]);
            return 2;
        }
    qr_Solution *sol;
    qr_Error err;
    int rc = qr_partials_merge(&sol, (const char *const *)argv + first,
                               (size_t)(argc - first), &err);
    /* SIGINT and SIGTERM wait for the table to be renamed into place (or
       its temporary file removed): no OUT.tmp left behind. */
    block_signals(1);
    if (rc == QR_OK) rc = qr_solution_save(sol, outp, &err);
    block_signals(0);
    if (rc != QR_OK) fprintf(stderr, "qmcrad: %s\n", err.message);
    qr_solution_free(sol);
    return rc == QR_OK ? 0 : 1;
}

/* What diff says of the error bars, and its decision: 0 agree, 1 differ. */
static int diff_report(const qr_Difference *d, const qr_Solution *const s[2],
                       double sigma, int plain)
{
    printf("  error bars: %d and %d replicas; Student's t, %.3g to %.3g degrees "
           "of freedom\n", s[0]->replicas, s[1]->replicas,
           d->tested ? d->dof_min : 0.0, d->tested ? d->dof_max : 0.0);
    printf("  values tested:                %zu of %zu", d->tested, 3 * s[0]->nelements);
    if (d->unhit)
        printf("; not %zu with no error bar on a replicated side and L unequal "
               "(hit by one run only)", d->unhit);
    if (d->few)
        printf("; not %zu estimated from fewer than %d hits (too skewed to test)",
               d->few, QR_DIFF_MIN_HITS);
    printf("\n  beyond 2, 3, 4 se:            %zu, %zu, %zu (expected if they agree: "
           "%.3g, %.3g, %.3g)\n", d->observed[0], d->observed[1], d->observed[2],
           d->expected[0], d->expected[1], d->expected[2]);
    printf("  worst |t|:                    %.3g (element %zu, channel %c)\n",
           d->worst_z, d->worst_z_element, "rgb"[d->worst_z_channel]);
    if (d->have_totals)
        printf("  t of the totals sum A L:      %.3g, %.3g, %.3g (r, g, b)\n",
               d->total_t[0], d->total_t[1], d->total_t[2]);
    if (d->min_is_total)
        printf("  smallest adjusted p:          %.3g (the total, channel %c)\n",
               d->min_adjusted, "rgb"[d->min_channel]);
    else
        printf("  smallest adjusted p:          %.3g (element %zu, channel %c)\n",
               d->min_adjusted, d->min_element, "rgb"[d->min_channel]);
    if (plain) {
        int status = d->beyond > 0;
        printf("%s: %zu of %zu values beyond %g sigma (a plain cut: --sigma)\n",
               status ? "differ" : "agree", d->beyond, d->tested, sigma);
        return status;
    }
    printf("%s: %zu of %zu hypotheses rejected at alpha %g (Holm)\n",
           d->differ ? "differ" : "agree", d->rejected,
           d->tested + (d->have_totals ? 3 : 0), d->alpha);
    return d->differ;
}

static int run_diff(int argc, char **argv)
{
    double tol = 0.01, sigma = 4, alpha = 0.01;
    const char *file[2] = {NULL, NULL};
    int nfiles = 0, plain = 0, have_alpha = 0;
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            fputs(diff_usage, stdout);
            return 0;
        } else if (!strcmp(argv[i], "--tol")) {
            if (i + 1 >= argc || parse_real(argv[++i], &tol) || !(tol >= 0))
                return usage_error("diff: --tol takes a number >= 0%s", "");
        } else if (!strcmp(argv[i], "--sigma")) {
            if (i + 1 >= argc || parse_real(argv[++i], &sigma) || !(sigma > 0))
                return usage_error("diff: --sigma takes a number > 0%s", "");
            plain = 1;
        } else if (!strcmp(argv[i], "--alpha")) {
            if (i + 1 >= argc || parse_real(argv[++i], &alpha) || !(alpha > 0 && alpha < 1))
                return usage_error("diff: --alpha takes a number in (0, 1)%s", "");
            have_alpha = 1;
        } else if (nfiles < 2 && argv[i][0] && argv[i][0] != '-') {
            file[nfiles++] = argv[i];
        } else {
            return usage_error("diff: '%s': two tables, and --tol, --alpha or --sigma",
                               argv[i]);
        }
    }
    if (nfiles != 2) return usage_error("diff: two tables needed%s", "");
    if (plain && have_alpha)
        return usage_error("diff: --alpha (Holm's test) or --sigma (a plain cut), "
                           "not both%s", "");
    qr_Solution *s[2] = {NULL, NULL};
    qr_Error err;
    qr_Difference d;
    int status = 2;
    for (int k = 0; k < 2; k++)
        if (qr_solution_load(&s[k], file[k], &err) != QR_OK) {
            fprintf(stderr, "qmcrad diff: %s\n", err.message);
            goto done;
        }
    if (qr_solution_compare_at(s[0], s[1], sigma, alpha, &d, &err) != QR_OK) {
        fprintf(stderr, "qmcrad diff: %s and %s: %s\n", file[0], file[1],
                err.message);
        goto done;
    }
    printf("%s against %s: %zu elements\n", file[0], file[1], s[0]->nelements);
    printf("  L1, area-weighted, relative:  %.6g\n", d.l1);
    printf("  RMS, area-weighted, relative: %.6g\n", d.rms);
    printf("  max relative:                 %.6g (element %zu, channel %c)\n",
           d.max, d.max_element, "rgb"[d.max_channel]);
    if (d.zero_mismatch)
        printf("  elements black in B, not in A: %zu\n", d.zero_mismatch);
    if (d.have_se) {
        status = diff_report(&d, (const qr_Solution *const *)s, sigma, plain);
    } else {
        status = d.l1 <= tol ? 0 : 1;
        printf("%s: L1 %.3g %s --tol %g\n", status ? "differ" : "agree", d.l1,
               status ? ">" : "<=", tol);
    }
done:
    qr_solution_free(s[0]);
    qr_solution_free(s[1]);
    return status;
}

/* The options before the command line: a 512 x 512 picture, 40 degrees. */
static void cli_defaults(Cli *c)
{
    memset(c, 0, sizeof *c);
    c->opt = qr_options_default();
    c->ropt = qr_render_options_default();
    c->ropt.camera.width = c->ropt.camera.height = 512;
    c->ropt.camera.fov = 40;
}

/* ---- qmcrad trace ---------------------------------------------------------- */

static void json3(const char *key, const double v[3])
{
    printf(",\"%s\":[%.17g,%.17g,%.17g]", key, v[0] + 0.0, v[1] + 0.0,
           v[2] + 0.0);
}

/* One JSON line a step, numbers %.17g: another build can compare them. */
static void print_event(void *ud, const qr_PathEvent *ev)
{
    (void)ud;
    if (ev->kind == QR_PATH_START) {
        printf("{\"event\":\"start\",\"reflections\":%d,\"coords\":[",
               (ev->ncoords - 4) / 2);
        for (int k = 0; k < ev->ncoords; k++)
            printf("%s%.17g", k ? "," : "", ev->coords[k]);
        printf("],\"emitter\":%zu,\"tri\":%d", ev->emitter, (int)ev->tri);
        json3("x", ev->x);
        json3("d", ev->d);
        json3("weight", ev->power);
    } else if (ev->kind == QR_PATH_HIT) {
        printf("{\"event\":\"hit\",\"segment\":%d,\"tri\":%d,\"element\":%zu,"
               "\"t\":%.17g", ev->segment, (int)ev->tri, ev->element, ev->t);
        json3("x", ev->x);
        json3("d", ev->d);
        json3("deposit", ev->power);
        if (ev->reflected) json3("weight_after", ev->after);
    } else {
        printf("{\"event\":\"escape\",\"segment\":%d", ev->segment);
        json3("x", ev->x);
        json3("d", ev->d);
        json3("lost", ev->power);
    }
    printf("}\n");
}

/* qmcrad trace --path I [options] scene.obj: the other options as for a
   solve (-n, --seq, --seed, --subdiv, --max-edge). */
static int run_trace(int argc, char **argv)
{
    char **args = malloc((size_t)argc * sizeof *args);
    uint64_t path = 0, end = 0;  /* end > 0: the paths path .. end-1 */
    int n = 1, have = 0;
    if (!args) return 1;
    args[0] = argv[0];
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "--path") && i + 1 < argc) {
            const char *v = argv[++i], *colon = strchr(v, ':');
            char first[32];
            if (colon && (size_t)(colon - v) < sizeof first) {
                memcpy(first, v, (size_t)(colon - v));
                first[colon - v] = 0;
            }
            if (colon ? (size_t)(colon - v) >= sizeof first || parse_count(first, &path) ||
                            parse_count(colon + 1, &end) || end <= path
                      : parse_count(v, &path)) {
                free(args);
                return usage_error("trace: --path '%s' is not I, or A:B with A < B",
                                   v);
            }
            have = 1;
        } else {
            args[n++] = argv[i];
        }
    }
    Cli c;
    cli_defaults(&c);
    int rc = have ? parse_args(&c, n, args)
                  : usage_error("%s", "trace: --path I is needed");
    free(args);
    if (rc) return rc < 0 ? 0 : rc;
    /* It writes nothing but its JSON lines: every output refused by name. */
    const char *refused = c.image ? "-o" : c.elements ? "--elements"
                        : c.particles ? "--particles" : c.partial ? "--partial"
                        : c.save_state ? "--save-state" : c.resume ? "--resume"
                        : c.opt.preview_every ? "--preview-every"
                        : c.opt.replicas > 1 ? "--replicas" : c.opt.shard_end ? "--paths"
                        : NULL;
    if (refused)
        return usage_error("trace writes JSON lines to stdout alone: %s is not "
                           "for it", refused);
    qr_Scene *scene = NULL;
    qr_Error err;
    if (end > c.opt.paths)
        return usage_error("trace: --path A:B goes past the -n paths%s", "");
    if (qr_scene_load(&scene, c.scene, &err) != QR_OK ||
        (end ? qr_trace_paths_told(scene, &c.opt, path, end, print_event, NULL, &err)
             : qr_trace_path(scene, &c.opt, path, print_event, NULL, &err)) != QR_OK) {
        fprintf(stderr, "%s\n", err.message);
        qr_scene_free(scene);
        return 1;
    }
    qr_scene_free(scene);
    return 0;
}

/* The options qmcrad-mpi cannot honour across ranks, refused by name (2);
   and fewer paths than ranks. */
static int mpi_refusals(const Cli *c)
{
    const char *no = c->save_state ? "--save-state" : c->resume ? "--resume"
                   : c->opt.preview_every ? "--preview-every" : NULL;
    if (no)
        return usage_error("qmcrad-mpi: %s is not for several processes (each "
                           "keeps only its own part's stops or previews): run it "
                           "with qmcrad", no);
    uint64_t n = c->opt.shard_end ? c->opt.shard_end - c->opt.shard_begin : c->opt.paths;
    if (n / (uint64_t)(c->opt.replicas > 1 ? c->opt.replicas : 1) < (uint64_t)c->ranks->size) {
        char msg[160];
        snprintf(msg, sizeof msg, "qmcrad-mpi: %llu paths a solve for %d ranks: fewer "
                 "paths than ranks", (unsigned long long)n, c->ranks->size);
        return usage_error("%s", msg);
    }
    return 0;
}

/* What every rank decides alike: the largest rc of all (one process: rc). */
static int agree(const Cli *c, int rc)
{
    return c->ranks ? c->ranks->agree(c->ranks->ud, rc) : rc;
}

/* Standard error to /dev/null (a rank but the first, while it does what
   the first says); the old descriptor, to give to speak_again, or -1. */
static int hush(void)
{
    fflush(stderr);
    int saved = dup(2), null = open("/dev/null", O_WRONLY);
    if (null >= 0) {
        dup2(null, 2);
        close(null);
    }
    return saved;
}

static void speak_again(int saved)
{
    if (saved < 0) return;
    fflush(stderr);
    dup2(saved, 2);
    close(saved);
}

int qrC_main(int argc, char **argv, const qrC_Ranks *ranks)
{
    const char *sub = argc > 1 ? argv[1] : "";
    if (ranks && (!strcmp(sub, "diff") || !strcmp(sub, "merge") || !strcmp(sub, "trace"))) {
        if (ranks->rank == 0)
            fprintf(stderr, "qmcrad-mpi: '%s' is qmcrad's, on one process: run "
                            "qmcrad %s\n", sub, sub);
        return 2;
    }
    if (!strcmp(sub, "diff")) return run_diff(argc, argv);
    if (!strcmp(sub, "merge")) return run_merge(argc, argv);
    if (!strcmp(sub, "trace")) return run_trace(argc, argv);
    catch_signals();
    Cli c;
    cli_defaults(&c);
    c.ranks = ranks;
    /* The command line and the outputs' checks are the same on every rank:
       the first alone says what is wrong. */
    int lead = !ranks || ranks->rank == 0, saved = lead ? -1 : hush();
    int rc = parse_args(&c, argc, argv);
    if (rc == 0 && ranks) rc = mpi_refusals(&c);
    if (rc) {
        speak_again(saved);
        return rc < 0 ? 0 : rc;
    }
    const char *inputs[2] = {c.scene, c.resume};
    if (lead && !(rc = outputs_distinct(&c, inputs, c.resume ? 2 : 1)))
        rc = outputs_writable(&c);
    if ((rc = agree(&c, rc))) {
        speak_again(saved);
        return rc;
    }
    if (ranks) {
        c.quiet |= !lead;  /* errors still said by every rank, progress by the first */
        c.opt.part = ranks->rank;
        c.opt.parts = ranks->size;
        c.opt.combine = ranks->combine;
        c.opt.combine_ud = ranks->ud;
    }
    speak_again(saved);

    qr_Error err;
    qr_Scene *scene = NULL;
    qr_Solution *sol = NULL;
    double t0 = now(), stops = 0;
    stage = "loading the scene";
    rc = qr_scene_load(&scene, c.scene, &err) != QR_OK;
    if (rc) fprintf(stderr, "%s\n", err.message);
    if ((rc = agree(&c, rc))) {
        qr_scene_free(scene);
        return rc;
    }
    if (!c.quiet) print_warnings(scene->warnings);
    c.loaded = scene;
    saved = lead ? -1 : hush();
    rc = lead ? outputs_distinct(&c, (const char *const *)scene->files, scene->nfiles) : 0;
    if (!rc && lead) rc = picture_possible(&c, scene);
    speak_again(saved);
    auto_mesh(&c, scene);
    if (c.auto_edge > 0 && !c.quiet)
        fprintf(stderr, "qmcrad: display mesh --max-edge %.4g (chosen for %llu paths: "
                "docs/USAGE.md, \"Shadows without flags\"; --max-edge 0: the triangles as they "
                "are)\n", c.auto_edge, (unsigned long long)c.opt.paths);
    if ((rc = agree(&c, rc))) {
        qr_scene_free(scene);
        return rc;
    }
    c.t_load = now() - t0;
    double ts = now();
    int status = solve(&c, scene, &sol);
    c.t_solve = now() - ts;
    stage = "writing the outputs";
    if (status == 0 && lead) status = write_outputs(&c, sol, &stops);
    if (status == 0 && !c.quiet) {
        print_summary(&c, scene, sol, now() - t0);
        if (c.image && qr_mesh_format(c.image))
            fprintf(stderr, "qmcrad: wrote %s (%zu triangles, exposure %+.2f "
                    "stops)\n", c.image, sol->nelements, stops);
        else if (c.image) {
            qr_RenderOptions ro = c.ropt;
            camera_merge(&c, &ro, &c.view);
            const double *e = ro.camera.eye, *a = ro.camera.at, *u = ro.camera.up;
            fprintf(stderr, "qmcrad: wrote %s (%dx%d, exposure %+.2f stops), camera "
                    "--eye %.6g,%.6g,%.6g --at %.6g,%.6g,%.6g --up %.6g,%.6g,%.6g%s\n",
                    c.image, c.ropt.camera.width, c.ropt.camera.height, stops,
                    e[0], e[1], e[2], a[0], a[1], a[2], u[0], u[1], u[2],
                    c.have_eye && c.have_at ? "" : " (chosen: docs/USAGE.md, "
                    "\"Default camera\")");
        }
    }
    qr_solution_free(sol);
    qr_scene_free(scene);
    return agree(&c, status);
}

#ifndef QRC_NO_MAIN
int main(int argc, char **argv)
{
    return qrC_main(argc, argv, NULL);
}
#endif
