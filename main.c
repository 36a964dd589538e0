/* main.c - the qmcrad command: a thin layer over the API of qmcrad.h that
   reads options, prints progress and a summary to stderr, and writes the
   outputs. Exit status: 0 ok, 1 bad input (or a failed write), 2 bad usage. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "qmcrad.h"

static const char *usage_text =
    "usage: qmcrad [options] scene.obj\n"
    "\n"
    "Solves the radiosity of a triangle scene by the quasi-random walk of\n"
    "A. Keller, \"Quasi-Monte Carlo Radiosity\" (1996).\n"
    "\n"
    "  -n N              paths to trace, 1 .. 2^36 (default 1e6; 1000000 and\n"
    "                    1e6 both work)\n"
    "  --elements FILE   write the element table to FILE ('-': stdout)\n"
    "  --seq NAME        halton (default): the quasi-random walk;\n"
    "                    random: the same walk on drand48 numbers\n"
    "  --seed S          seed of --seq random (default 0)\n"
    "  -q                no progress and no summary on stderr\n"
    "  --help            this text\n"
    "  --version         the version\n"
    "\n"
    "Exit status: 0 ok, 1 bad input or failed write, 2 bad usage.\n";

typedef struct Progress {
    double start, last;
    int tty;
} Progress;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void on_progress(void *ud, uint64_t done, uint64_t total)
{
    Progress *p = ud;
    double t = now();
    /* On a terminal: a line redrawn 4 times a second; in a log: every 10 s. */
    if (t - p->last < (p->tty ? 0.25 : 10) || done == total) return;
    p->last = t;
    fprintf(stderr, "%sqmcrad: %5.1f%% of %llu paths, %.0f s%s",
            p->tty ? "\r" : "", 100.0 * (double)done / (double)total,
            (unsigned long long)total, t - p->start, p->tty ? "" : "\n");
}

static int usage_error(const char *fmt, const char *arg)
{
    fprintf(stderr, "qmcrad: ");
    fprintf(stderr, fmt, arg);
    fprintf(stderr, "\nTry 'qmcrad --help'.\n");
    return 2;
}

/* "1000000" or "1e6": a whole number of paths. */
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

int main(int argc, char **argv)
{
    qr_Options opt = qr_options_default();
    const char *scene_path = NULL, *elements = NULL;
    int quiet = 0;

    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *val = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            fputs(usage_text, stdout);
            return 0;
        } else if (!strcmp(a, "--version")) {
            printf("qmcrad %s\n", QR_VERSION);
            return 0;
        } else if (!strcmp(a, "-q")) {
            quiet = 1;
        } else if (!strcmp(a, "-n") || !strcmp(a, "--elements") ||
                   !strcmp(a, "--seq") || !strcmp(a, "--seed")) {
            if (!val) return usage_error("%s needs a value", a);
            i++;
            if (!strcmp(a, "-n")) {
                if (parse_count(val, &opt.paths) || opt.paths < 1 ||
                    opt.paths > QR_MAX_PATHS)
                    return usage_error("-n: '%s' is not a whole number of "
                                       "paths in 1 .. 2^36", val);
            } else if (!strcmp(a, "--elements")) {
                elements = val;
            } else if (!strcmp(a, "--seq")) {
                if (!strcmp(val, "halton")) opt.sequence = QR_SEQ_HALTON;
                else if (!strcmp(val, "random")) opt.sequence = QR_SEQ_RANDOM;
                else return usage_error("--seq: unknown sequence '%s' "
                                        "(halton or random)", val);
            } else if (parse_count(val, &opt.seed)) {
                return usage_error("--seed: '%s' is not a whole number", val);
            }
        } else if (a[0] == '-' && a[1]) {
            return usage_error("unknown option '%s'", a);
        } else if (scene_path) {
            return usage_error("one scene only ('%s' is the second)", a);
        } else {
            scene_path = a;
        }
    }
    if (!scene_path) return usage_error("%s", "no scene given");

    qr_Error err;
    qr_Scene *scene = NULL;
    qr_Solution *sol = NULL;
    int status = 1;
    double t0 = now();
    if (qr_scene_load(&scene, scene_path, &err) != QR_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    if (scene->warnings && !quiet) {
        for (const char *w = scene->warnings; *w;) {
            const char *nl = strchr(w, '\n');
            fprintf(stderr, "qmcrad: warning: %.*s\n", (int)(nl - w), w);
            w = nl + 1;
        }
    }
    Progress prog = {now(), now(), isatty(2)};
    if (!quiet) {
        opt.progress = on_progress;
        opt.progress_ud = &prog;
    }
    if (qr_solve(&sol, scene, &opt, &err) != QR_OK) {
        if (prog.tty && !quiet) fputc('\n', stderr);
        fprintf(stderr, "%s\n", err.message);
        goto done;
    }
    if (prog.tty && !quiet && now() - prog.start >= 0.25)
        fprintf(stderr, "\r%60s\r", "");
    if (!quiet) {
        fprintf(stderr, "qmcrad: %s: %zu triangles, %zu elements\n",
                scene_path, scene->ntriangles, sol->nelements);
        fprintf(stderr,
                "qmcrad: %llu paths (%s), %llu rays, rho_bar %.4f, "
                "%.2f s tracing (%.2f s in all), %.2f Mrays/s\n",
                (unsigned long long)sol->paths,
                sol->sequence == QR_SEQ_RANDOM ? "random" : "halton",
                (unsigned long long)sol->rays, sol->rho_bar,
                sol->trace_seconds, now() - t0,
                sol->trace_seconds > 0
                    ? (double)sol->rays / sol->trace_seconds / 1e6 : 0.0);
        if (sol->untraced)
            fprintf(stderr, "qmcrad: the scheduler left paths 0..%llu "
                            "untraced (README, Departures)\n",
                    (unsigned long long)sol->untraced - 1);
    }
    if (elements && qr_solution_save(sol, elements, &err) != QR_OK) {
        fprintf(stderr, "%s\n", err.message);
        goto done;
    }
    status = 0;
done:
    qr_solution_free(sol);
    qr_scene_free(scene);
    return status;
}
