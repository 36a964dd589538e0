/* tests/test.c - qmcrad's test runner. Every check compares against a value
   obtained independently: hand-computed radical inverses, a brute-force ray
   caster, closed-form form factors, the exact furnace solution. Ends with
   the line "N passed, N failed"; exit 1 on any failure.

   QR_TEST_QUICK=1 (the sanitizer build) shrinks the loop counts, never the
   tolerances. Run from the repository root: the CLI tests call ./qmcrad. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "qr_internal.h"

static int passed, failed, quick;

#define CHECK(cond, ...)                                                    \
    do {                                                                    \
        if (cond) {                                                         \
            passed++;                                                       \
        } else {                                                            \
            failed++;                                                       \
            printf("%s:%d: FAIL: ", __FILE__, __LINE__);                    \
            printf(__VA_ARGS__);                                            \
            printf("\n");                                                   \
        }                                                                   \
    } while (0)

#define PI 3.14159265358979323846

/* ---- Helpers -------------------------------------------------------------- */

static char tmpdir[256];

static void write_text(const char *name, const char *text)
{
    char path[512];
    snprintf(path, sizeof path, "%s/%s", tmpdir, name);
    FILE *f = fopen(path, "wb");
    if (!f) { perror(path); exit(1); }
    fputs(text, f);
    fclose(f);
}

/* Runs ./qmcrad with args, stderr to a file; returns the exit status. */
static int run_cli(const char *args, char *errbuf, size_t errlen)
{
    char cmd[2048], errpath[512];
    snprintf(errpath, sizeof errpath, "%s/stderr.txt", tmpdir);
    snprintf(cmd, sizeof cmd, "./qmcrad %s 2>%s >/dev/null", args, errpath);
    int st = system(cmd);
    if (errbuf) {
        FILE *f = fopen(errpath, "rb");
        size_t n = f ? fread(errbuf, 1, errlen - 1, f) : 0;
        errbuf[n] = 0;
        if (f) fclose(f);
    }
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

static qr_Scene *parse(const char *text, qr_Error *err)
{
    qr_Scene *s;
    qr_scene_parse(&s, "mem.obj", text, strlen(text), NULL, NULL, err);
    return s;
}

static qr_Solution *solve(const qr_Scene *s, uint64_t n, qr_Sequence seq)
{
    qr_Options opt = qr_options_default();
    qr_Error err;
    qr_Solution *sol;
    opt.paths = n;
    opt.sequence = seq;
    opt.seed = 1;
    if (qr_solve(&sol, s, &opt, &err) != QR_OK) {
        printf("solve: %s\n", err.message);
        return NULL;
    }
    return sol;
}

static uint64_t rng_state = 88172645463325252ull;
static double rnd(void)  /* xorshift64*: test inputs only */
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (double)((rng_state * 2685821657736338717ull) >> 11) * 0x1p-53;
}

/* ---- 1. Halton ------------------------------------------------------------ */

/* phi_b(i) summed digit by digit in long double: the definition. */
static long double radical_inverse_naive(uint32_t b, uint64_t i)
{
    long double x = 0, f = 1.0L / b;
    for (; i; i /= b, f /= b) x += (long double)(i % b) * f;
    return x;
}

static void test_halton(void)
{
    static const double base2[] = {0, .5, .25, .75, .125, .625, .375, .875,
                                   .0625};
    static const double base3[] = {0, 1. / 3, 2. / 3, 1. / 9, 4. / 9, 7. / 9,
                                   2. / 9, 5. / 9, 8. / 9, 1. / 27};
    for (int i = 0; i < 9; i++)
        CHECK(qr_radical_inverse(2, i) == base2[i], "phi_2(%d)", i);
    for (int i = 0; i < 10; i++)
        CHECK(fabs(qr_radical_inverse(3, i) - base3[i]) < 1e-16, "phi_3(%d)", i);
    /* 7 = 12 in base 5: 2/5 + 1/25; 1000 = 1111101000 in base 2. */
    CHECK(fabs(qr_radical_inverse(5, 7) - 0.44) < 1e-16, "phi_5(7)");
    CHECK(qr_radical_inverse(2, 1000) == 0.0927734375, "phi_2(1000)");
    CHECK(fabs(qr_radical_inverse(7919, 7920) - (1. / 7919 + 1. / 7919 / 7919))
          < 1e-18, "phi_7919(7920)");

    qr_HaltonTable t;
    qr_Halton h;
    CHECK(qr_halton_table_init(&t, 1000) == QR_OK, "table of 1000 primes");
    CHECK(t.base[0] == 2 && t.base[1] == 3 && t.base[24] == 97 &&
          t.base[999] == 7919, "primes 1, 2, 25, 1000 are 2, 3, 97, 7919");

    /* The direct values against the definition, at random indices. */
    double worst = 0;
    for (int k = 0; k < 20000; k++) {
        int d = (int)(rnd() * 1000);
        uint64_t i = (uint64_t)(rnd() * (double)QR_MAX_PATHS);
        double e = fabs((double)(qr_halton_direct(&t, d, i) -
                                 radical_inverse_naive(t.base[d], i)));
        if (e > worst) worst = e;
    }
    CHECK(worst < 2e-16, "direct vs naive: worst error %g", worst);

    /* Stepping against the direct value, bit for bit, from several starts. */
    qr_halton_init(&h, &t, 64);
    uint64_t starts[] = {0, 123456789, QR_MAX_PATHS - 1000001};
    int steps = quick ? 20000 : 1000000;
    for (int s = 0; s < 3; s++) {
        long bad = 0;
        qr_halton_seek(&h, starts[s], 64);
        for (int k = 0; k < steps; k++) {
            for (int d = 0; d < 64; d++)
                bad += qr_halton_value(&h, d) !=
                       qr_halton_direct(&t, d, starts[s] + (uint64_t)k);
            qr_halton_step(&h);
        }
        CHECK(bad == 0, "stepped != direct %ld times from %llu", bad,
              (unsigned long long)starts[s]);
    }
    /* A value never reaches 1: the largest index in base 2 with 53 ones. */
    CHECK(qr_halton_direct(&t, 0, (1ull << 53) - 1) < 1, "phi < 1");
    qr_halton_free(&h);
    qr_halton_table_free(&t);

    /* drand48: skipping n steps equals stepping n times; srand48(0) gives
       the well-known first output 0.170828036106. */
    uint64_t x = qr_lcg_seed(0), y = x;
    double first = qr_lcg_next(&x);
    CHECK(fabs(first - 0.170828036106) < 1e-12, "drand48 first %.12f", first);
    x = qr_lcg_seed(7);
    y = x;
    for (int k = 0; k < 12345; k++) qr_lcg_next(&x);
    CHECK(qr_lcg_skip(y, 12345) == x, "lcg skip");
}

/* ---- 2. Scheduler ----------------------------------------------------------- */

static void test_scheduler(void)
{
    qr_Range r[256];
    uint64_t un;
    /* N = 10, rho = 1/2: start 10, 5, 2.5, 1.25, 0.625, 0.3125. */
    int n = qr_schedule(10, 0.5, r, 64, &un);
    CHECK(n == 4 && un == 0, "N=10: %d ranges, untraced %llu", n,
          (unsigned long long)un);
    uint64_t want[4][2] = {{5, 10}, {2, 5}, {1, 2}, {0, 1}};
    for (int k = 0; k < 4 && k < n; k++)
        CHECK(r[k].begin == want[k][0] && r[k].end == want[k][1] &&
              r[k].reflections == k, "N=10 range %d", k);
    /* rho = 0: every path is a single ray. */
    n = qr_schedule(1000, 0, r, 64, &un);
    CHECK(n == 1 && r[0].begin == 0 && r[0].end == 1000 && un == 0, "rho=0");
    /* N = 3, rho = 0.9: 3 -> 2.7 -> 2.43, floor stops falling at 2. */
    n = qr_schedule(3, 0.9, r, 64, &un);
    CHECK(n == 1 && r[0].begin == 2 && r[0].end == 3 && un == 2, "N=3 rho=.9");
    n = qr_schedule(1, 0.5, r, 64, &un);
    CHECK(n == 1 && r[0].begin == 0 && r[0].end == 1, "N=1");

    /* Paths with at least j reflections: floor(N rho^j), by powl; where
       N rho^j lies within the double product's rounding of an integer, the
       floor may land on either side (1000 * 0.7 is 700 in doubles, but
       699.99999999999995 in long double, and 700 * 0.7 is 489.99999999999994
       in doubles). */
    double rhos[] = {0.25, 0.5, 0.5631, 0.7, 0.9};
    uint64_t ns[] = {1000, 1000000, 123457};
    for (int a = 0; a < 5; a++)
        for (int b = 0; b < 3; b++) {
            n = qr_schedule(ns[b], rhos[a], r, 256, &un);
            int ok = n > 0 && r[0].end == ns[b];
            for (int j = 0; j < n; j++) {
                long double x = (long double)ns[b] * powl(rhos[a], j + 1);
                long double near = roundl(x);
                uint64_t f = (uint64_t)floorl(x);
                int tie = fabsl(x - near) < 1e-9L * x;
                ok &= (r[j].begin == f ||
                       (tie && (r[j].begin == (uint64_t)near ||
                                r[j].begin == (uint64_t)near - 1))) &&
                      r[j].reflections == j;
                if (j > 0) ok &= r[j].end == r[j - 1].begin;
            }
            ok &= un == r[n - 1].begin && (rhos[a] > 0.5 || un == 0);
            CHECK(ok, "floor rule N=%llu rho=%g", (unsigned long long)ns[b],
                  rhos[a]);
        }
}

/* ---- 3. Ray caster ------------------------------------------------------------ */

static void random_dir(double d[3])
{
    double z = 2 * rnd() - 1, p = 2 * PI * rnd(), r = sqrt(1 - z * z);
    d[0] = r * cos(p);
    d[1] = r * sin(p);
    d[2] = z;
}

/* Rays from points on the scene's triangles (as the walk casts them) and
   from random points in its box: BVH and brute force agree. */
static void compare_casts(const qr_Scene *s, int nrays, const char *what)
{
    qr_Bvh bvh;
    qr_Error err;
    if (qr_bvh_build(&bvh, s, &err) != QR_OK) {
        CHECK(0, "%s: build: %s", what, err.message);
        return;
    }
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (size_t i = 0; i < s->nvertices; i++)
        for (int k = 0; k < 3; k++) {
            lo[k] = fmin(lo[k], s->vertices[i][k]);
            hi[k] = fmax(hi[k], s->vertices[i][k]);
        }
    int bad = 0, hits = 0;
    for (int r = 0; r < nrays; r++) {
        double o[3], d[3];
        int32_t skip = -1;
        random_dir(d);
        if (r % 2) {
            skip = (int32_t)(rnd() * (double)s->ntriangles);
            const qr_Triangle *t = &s->triangles[skip];
            double u = rnd(), v = rnd();
            if (u + v > 1) { u = 1 - u; v = 1 - v; }
            for (int k = 0; k < 3; k++)
                o[k] = (1 - u - v) * s->vertices[t->v[0]][k] +
                       u * s->vertices[t->v[1]][k] + v * s->vertices[t->v[2]][k];
        } else {
            for (int k = 0; k < 3; k++) o[k] = lo[k] + rnd() * (hi[k] - lo[k]);
        }
        qr_Hit a, b;
        int ha = qr_bvh_intersect(&bvh, o, d, INFINITY, skip, &a);
        int hb = qr_bvh_intersect_brute(&bvh, o, d, INFINITY, skip, &b);
        hits += hb;
        if (ha != hb || (hb && (a.t != b.t)))
            bad++;
        else if (hb && a.tri != b.tri) {
            /* Only an exact tie of distances may pick another triangle. */
            bad += a.t != b.t;
        }
    }
    CHECK(bad == 0, "%s: %d of %d rays differ from brute force", what, bad,
          nrays);
    CHECK(hits > nrays / 100, "%s: only %d hits", what, hits);
    qr_bvh_free(&bvh);
}

static qr_Scene *triangle_soup(int n)
{
    qr_Scene *s = calloc(1, sizeof *s);
    strcpy(s->name, "soup");
    s->nvertices = 3 * (size_t)n;
    s->ntriangles = (size_t)n;
    s->vertices = malloc(s->nvertices * sizeof *s->vertices);
    s->triangles = malloc(s->ntriangles * sizeof *s->triangles);
    s->materials = calloc(1, sizeof *s->materials);
    s->nmaterials = 1;
    for (int i = 0; i < n; i++) {
        double c[3], size = 0.02 + 0.2 * rnd();
        for (int k = 0; k < 3; k++) c[k] = rnd();
        for (int v = 0; v < 3; v++) {
            for (int k = 0; k < 3; k++)
                s->vertices[3 * i + v][k] = c[k] + size * (rnd() - 0.5);
            s->triangles[i].v[v] = 3 * i + v;
        }
        s->triangles[i].material = 0;
    }
    return s;
}

/* A closed cube of 12 triangles: every ray from inside must hit, also the
   rays aimed exactly at its edges, diagonals and corners. */
static void test_watertight(void)
{
    const char *cube =
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\n"
        "v 0 1 1\nf 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n"
        "f 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6\n";
    qr_Error err;
    qr_Scene *s = parse(cube, &err);
    qr_Bvh bvh;
    qr_bvh_build(&bvh, s, &err);
    int miss = 0, n = quick ? 20000 : 100000;
    for (int r = 0; r < n; r++) {
        double o[3], target[3], d[3];
        for (int k = 0; k < 3; k++) o[k] = 0.05 + 0.9 * rnd();
        /* A point on an edge or a face diagonal of the cube. */
        int axis = r % 3;
        double t = rnd();
        for (int k = 0; k < 3; k++) target[k] = (rnd() < 0.5) ? 0 : 1;
        if (r % 7 == 0) {
            target[axis] = t;                           /* a cube edge */
        } else if (r % 7 < 4) {
            target[axis] = t;                           /* a face diagonal */
            target[(axis + 1) % 3] = target[(axis + 2) % 3] ? 1 - t : t;
        }                                               /* else a corner */
        for (int k = 0; k < 3; k++) d[k] = target[k] - o[k];
        qr_Hit h;
        if (!qr_bvh_intersect(&bvh, o, d, INFINITY, -1, &h)) miss++;
    }
    CHECK(miss == 0, "%d of %d rays at edges and corners escaped the cube",
          miss, n);
    qr_bvh_free(&bvh);
    qr_scene_free(s);
}

static void test_bvh(void)
{
    int n = quick ? 10000 : 100000;
    for (int k = 0; k < 3; k++) {
        qr_Scene *s = triangle_soup(k == 0 ? 10 : k == 1 ? 1000 : 5000);
        compare_casts(s, n, k == 0 ? "soup of 10" : k == 1 ? "soup of 1000"
                                                           : "soup of 5000");
        qr_scene_free(s);
    }
    const char *files[] = {"scenes/cornell.obj", "scenes/furnace.obj"};
    for (int k = 0; k < 2; k++) {
        qr_Scene *s;
        qr_Error err;
        if (qr_scene_load(&s, files[k], &err) != QR_OK) {
            CHECK(0, "%s", err.message);
            continue;
        }
        compare_casts(s, n, files[k]);
        qr_scene_free(s);
    }
    test_watertight();
}

/* ---- 4. Loader ------------------------------------------------------------------ */

static int tri_is(const qr_Scene *s, size_t i, int a, int b, int c)
{
    const qr_Triangle *t = &s->triangles[i];
    return t->v[0] == a && t->v[1] == b && t->v[2] == c;
}

static void test_loader_forms(void)
{
    qr_Error err;
    qr_Scene *s = parse(
        "# all face forms\r\nv 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\n"
        "vt 0 0\nvn 0 0 1\no thing\ng group\ns 1\n"
        "f 1 2 3\nf 1/1 2/1 3/1\nf 1//1 2//1 3//1\nf 1/1/1 2/1/1 3/1/1\n"
        "f -4 -3 -2\n\n   \t f 1 2 3 4\n", &err);
    CHECK(s != NULL, "forms: %s", s ? "" : err.message);
    if (!s) return;
    CHECK(s->nvertices == 4 && s->ntriangles == 7, "forms: %zu v %zu t",
          s->nvertices, s->ntriangles);
    int ok = 1;
    for (int i = 0; i < 5; i++) ok &= tri_is(s, i, 0, 1, 2);
    CHECK(ok, "forms: every form gives the triangle 0 1 2");
    CHECK(tri_is(s, 5, 0, 1, 2) && tri_is(s, 6, 0, 2, 3), "quad fanned");
    CHECK(s->nmaterials == 1 && !strcmp(s->materials[0].name, "(default)") &&
          s->materials[0].kd[0] == 0.5, "default material");
    qr_scene_free(s);

    /* A pentagon fans as (0,1,2), (0,2,3), (0,3,4). */
    s = parse("v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\nf 1 2 3 4 5\n",
              &err);
    CHECK(s && s->ntriangles == 3 && tri_is(s, 0, 0, 1, 2) &&
          tri_is(s, 1, 0, 2, 3) && tri_is(s, 2, 0, 3, 4), "pentagon");
    qr_scene_free(s);

    /* Files: mtllib with two names relative to the OBJ's folder, tab-indented
       exporter MTL, a missing texture (a warning), usemtl switching. */
    write_text("a.mtl", "newmtl white\n\tKd 0.8 0.8 0.8\n\tNs 10\n\tNi 1.5\n"
                        "\td 1\n\tTr 0\n\tTf 1 1 1\n\tillum 2\n\tKa 0 0 0\n"
                        " Ks 0.2 0.2 0.2\n\tmap_Kd missing.png\n");
    write_text("b.mtl", "newmtl lamp\r\nKd 0.5\r\nKe 2 3 4\r\n");
    write_text("two.obj", "mtllib a.mtl b.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
                          "usemtl white\nf 1 2 3\nusemtl lamp\nf 1 3 2\n");
    char path[512];
    snprintf(path, sizeof path, "%s/two.obj", tmpdir);
    CHECK(qr_scene_load(&s, path, &err) == QR_OK, "two mtllibs: %s",
          err.message);
    if (s) {
        CHECK(s->nmaterials == 2 && s->triangles[0].material == 0 &&
              s->triangles[1].material == 1, "materials assigned");
        CHECK(s->materials[0].kd[1] == 0.8 && s->materials[0].ks[0] == 0.2 &&
              s->materials[0].ni == 1.5, "tab-indented MTL read");
        CHECK(s->materials[1].kd[2] == 0.5 && s->materials[1].ke[2] == 4,
              "Kd with one value, Ke");
        CHECK(s->warnings && strstr(s->warnings, "a.mtl:11: texture") &&
              strstr(s->warnings, "missing.png"), "texture warning: %s",
              s->warnings ? s->warnings : "(none)");
        qr_scene_free(s);
    }
}

/* Each bad input: the message names file:line and the CLI exits 1. */
static void bad_input(const char *obj, const char *mtl, const char *want)
{
    char args[1024], errs[2048];
    write_text("bad.mtl", mtl ? mtl : "newmtl m\nKd 0.5 0.5 0.5\nKe 1 1 1\n");
    write_text("bad.obj", obj);
    snprintf(args, sizeof args, "-q -n 1000 %s/bad.obj", tmpdir);
    int st = run_cli(args, errs, sizeof errs);
    const char *nl = strchr(errs, '\n');
    CHECK(st == 1 && strstr(errs, want) && nl && !nl[1],
          "bad input: want status 1 and one line '%s', got %d: %s", want, st,
          errs);
}

static void test_loader_errors(void)
{
    const char *tri = "mtllib bad.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\n";
    char obj[1024];
#define BAD(extra, mtl, want)                                                 \
    do {                                                                      \
        snprintf(obj, sizeof obj, "%s%s", tri, extra);                        \
        bad_input(obj, mtl, want);                                            \
    } while (0)
    BAD("f 1 2 4\n", NULL, "bad.obj:6: vertex index 4 out of range");
    BAD("f 1 2 -4\n", NULL, "bad.obj:6: vertex index -4 out of range");
    BAD("f 0 1 2\n", NULL, "bad.obj:6: vertex index 0");
    BAD("f 1 2\n", NULL, "bad.obj:6: face with 2 vertices");
    BAD("f 1 2 x\n", NULL, "bad.obj:6: malformed face corner 'x'");
    BAD("v 1 2 abc\nf 1 2 3\n", NULL, "bad.obj:6: malformed number 'abc'");
    BAD("v 1 nan 0\nf 1 2 3\n", NULL, "bad.obj:6: number 'nan' is not finite");
    BAD("v 1 inf 0\nf 1 2 3\n", NULL, "bad.obj:6: number 'inf' is not finite");
    BAD("v 1 1\nf 1 2 3\n", NULL, "bad.obj:6: 'v' takes 3 coordinates");
    BAD("usemtl nothing\nf 1 2 3\n", NULL,
        "bad.obj:6: unknown material 'nothing'");
    BAD("f 1 2 3\n", "newmtl m\nKd 0.5 1.5 0.5\n",
        "bad.mtl:2: Kd 1.5 is outside [0,1]");
    BAD("f 1 2 3\n", "newmtl m\nKd 0.5 0.5 0.5\nKe 1 -1 1\n",
        "bad.mtl:3: Ke -1 is negative");
    BAD("f 1 2 3\n", "Kd 0.5 0.5 0.5\n", "bad.mtl:1: 'Kd' before any newmtl");
    BAD("f 1 2 3\n", "newmtl m\nKd 0.5 0.5\n", "bad.mtl:2: 'Kd' takes 3");
    BAD("f 1 2 3\n", "newmtl m\nKd 0.5 0.5 0.5\n", "the scene has no light");
    bad_input("mtllib nowhere.mtl\n", NULL,
              "bad.obj:1: cannot read material library");
#undef BAD
    char args[1200], errs[2048];
    snprintf(args, sizeof args, "%s/does-not-exist.obj", tmpdir);
    int st = run_cli(args, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "does-not-exist.obj: cannot read"),
          "missing file: %d %s", st, errs);

    /* Zero-area triangles: kept in the table with area 0, one warning. */
    write_text("deg.mtl", "newmtl m\nKd 0.5 0.5 0.5\nKe 1 1 1\n");
    write_text("deg.obj", "mtllib deg.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\n"
                          "v 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\nf 1 1 2\n");
    char table[512];
    snprintf(table, sizeof table, "%s/deg.elements", tmpdir);
    snprintf(args, sizeof args, "-n 1000 --elements %s %s/deg.obj", table,
             tmpdir);
    st = run_cli(args, errs, sizeof errs);
    CHECK(st == 0 && strstr(errs, "deg.obj: 2 triangles of zero area"),
          "zero-area warning: %d %s", st, errs);
    qr_Scene *s;
    qr_Error err;
    snprintf(args, sizeof args, "%s/deg.obj", tmpdir);
    if (qr_scene_load(&s, args, &err) == QR_OK) {
        qr_Solution *sol = solve(s, 10000, QR_SEQ_HALTON);
        CHECK(sol && sol->nelements == 3 && sol->elements[1].area == 0 &&
              sol->elements[2].area == 0 && sol->elements[1].phi[0] == 0 &&
              sol->elements[2].phi[0] == 0, "zero-area rows kept, never hit");
        qr_solution_free(sol);
        qr_scene_free(s);
    }

    /* Usage errors exit 2. */
    CHECK(run_cli("-n abc scenes/squares.obj", NULL, 0) == 2, "-n abc");
    CHECK(run_cli("-n 0 scenes/squares.obj", NULL, 0) == 2, "-n 0");
    CHECK(run_cli("--seq sobol scenes/squares.obj", NULL, 0) == 2, "--seq");
    CHECK(run_cli("--frobnicate scenes/squares.obj", NULL, 0) == 2, "option");
    CHECK(run_cli("", NULL, 0) == 2, "no scene");
    CHECK(run_cli("--help", NULL, 0) == 0, "--help");
    CHECK(run_cli("--version", NULL, 0) == 0, "--version");
}

/* ---- 5. First bounce: the form factor of two opposed squares ------------------- */

/* Directly opposed parallel rectangles a x b at distance c (Siegel and
   Howell, Thermal Radiation Heat Transfer, view factor C-11). */
static double ff_parallel(double a, double b, double c)
{
    double x = a / c, y = b / c, x1 = 1 + x * x, y1 = 1 + y * y;
    return 2 / (PI * x * y) *
           (0.5 * log(x1 * y1 / (x1 + y * y)) + x * sqrt(y1) * atan(x / sqrt(y1)) +
            y * sqrt(x1) * atan(y / sqrt(x1)) - x * atan(x) - y * atan(y));
}

static void test_form_factor(void)
{
    double ds[] = {0.5, 1, 2};
    for (int k = 0; k < 3; k++) {
        char obj[512];
        snprintf(obj, sizeof obj,
                 "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                 "v 0 0 %g\nv 1 0 %g\nv 1 1 %g\nv 0 1 %g\n"
                 "f 1 2 3 4\nf 5 8 7 6\n", ds[k], ds[k], ds[k], ds[k]);
        qr_Error err;
        qr_Scene *s = parse(obj, &err);
        /* The default material; make the emitter emit and both black. */
        s->materials[0].kd[0] = s->materials[0].kd[1] = s->materials[0].kd[2] = 0;
        s->materials = realloc(s->materials, 2 * sizeof *s->materials);
        s->materials[1] = s->materials[0];
        s->materials[1].ke[0] = s->materials[1].ke[1] = s->materials[1].ke[2] = 1;
        s->nmaterials = 2;
        s->triangles[0].material = s->triangles[1].material = 1;
        qr_Solution *sol = solve(s, quick ? 100000 : 1000000, QR_SEQ_HALTON);
        if (sol) {
            double got = sol->elements[2].phi[0] + sol->elements[3].phi[0];
            double want = PI * ff_parallel(1, 1, ds[k]);
            CHECK(fabs(got / want - 1) < 0.005,
                  "form factor d=%g: %.6f vs exact %.6f (%.3f%%)", ds[k], got,
                  want, 100 * (got / want - 1));
            printf("form factor d=%g: Phi %.6f, exact %.6f, error %+.4f%%\n",
                   ds[k], got, want, 100 * (got / want - 1));
            CHECK(fabs(sol->escaped[0] + got - PI) < 1e-9,
                  "emitted = received + escaped");
        }
        qr_solution_free(sol);
        qr_scene_free(s);
    }
    CHECK(fabs(ff_parallel(1, 1, 1) - 0.19982) < 1e-5, "F(1,1,1) = 0.19982");
}

/* ---- 6. The closed furnace ---------------------------------------------------------- */

static void test_furnace(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/furnace.obj", &err) != QR_OK) {
        CHECK(0, "%s", err.message);
        return;
    }
    for (int q = 0; q < 2; q++) {
        qr_Sequence seq = q ? QR_SEQ_RANDOM : QR_SEQ_HALTON;
        qr_Solution *sol = solve(s, quick ? 100000 : 1000000, seq);
        if (!sol) continue;
        double a = 0, m = 0, worst = 0;
        for (size_t i = 0; i < sol->nelements; i++) {
            const qr_Element *e = &sol->elements[i];
            a += e->area;
            m += e->area * e->L[0];
            worst = fmax(worst, fabs(e->L[0] / 2 - 1));
            CHECK(e->L[0] == e->L[1] && e->L[1] == e->L[2], "grey");
        }
        m /= a;
        const char *name = q ? "random" : "halton";
        printf("furnace %s: %zu elements, mean L %.6f (%+.4f%%), worst "
               "element %.3f%%\n", name, sol->nelements, m, 100 * (m / 2 - 1),
               100 * worst);
        CHECK(fabs(m / 2 - 1) < 0.005, "furnace %s: mean %.6f", name, m);
        CHECK(worst < (quick ? 0.15 : 0.05), "furnace %s: worst element %.3f%%",
              name, 100 * worst);
        qr_solution_free(sol);
    }
    qr_scene_free(s);
}

/* ---- 7. Determinism and the pure-function property ------------------------------------ */

static char *read_rows(const char *path)
{
    char *data;
    size_t len;
    if (qr_read_file(NULL, path, &data, &len)) return NULL;
    /* Blank out the timing line. */
    char *t = strstr(data, "# trace_seconds:");
    if (t) for (; *t != '\n'; t++) *t = ' ';
    data = realloc(data, len + 1);
    data[len] = 0;
    return data;
}

static void test_determinism(void)
{
    char args[512], p1[300], p2[300];
    snprintf(p1, sizeof p1, "%s/one.elements", tmpdir);
    snprintf(p2, sizeof p2, "%s/two.elements", tmpdir);
    for (int q = 0; q < 2; q++) {
        const char *seq = q ? "random --seed 5" : "halton";
        snprintf(args, sizeof args, "-q -n 1e5 --seq %s --elements %s "
                 "scenes/cornell.obj", seq, p1);
        CHECK(run_cli(args, NULL, 0) == 0, "run 1");
        snprintf(args, sizeof args, "-q -n 100000 --seq %s --elements %s "
                 "scenes/cornell.obj", seq, p2);
        CHECK(run_cli(args, NULL, 0) == 0, "run 2");
        char *a = read_rows(p1), *b = read_rows(p2);
        CHECK(a && b && !strcmp(a, b), "two %s runs differ", seq);
        CHECK(a && strstr(a, "# qmcrad elements v1\n# paths: 100000\n"),
              "table header");
        free(a);
        free(b);
    }

    /* Shards: paths [0, k) and [k, N) traced alone add up to the whole. */
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    qr_Solution *all, *p, *r;
    opt.paths = 30000;
    qr_solve(&all, s, &opt, &err);
    opt.shard_begin = 0;
    opt.shard_end = 12345;
    qr_solve(&p, s, &opt, &err);
    opt.shard_begin = 12345;
    opt.shard_end = 30000;
    qr_solve(&r, s, &opt, &err);
    double worst = 0;
    for (size_t i = 0; i < all->nelements; i++)
        for (int c = 0; c < 3; c++) {
            double x = all->elements[i].phi[c],
                   y = p->elements[i].phi[c] + r->elements[i].phi[c];
            worst = fmax(worst, fabs(x - y) / fmax(fabs(x), 1e-300));
        }
    CHECK(worst < 1e-12, "shards differ from the whole by %g", worst);
    CHECK(all->rays == p->rays + r->rays, "shard rays add up");
    qr_solution_free(all);
    qr_solution_free(p);
    qr_solution_free(r);
    qr_scene_free(s);
}

int main(void)
{
    quick = getenv("QR_TEST_QUICK") != NULL;
    snprintf(tmpdir, sizeof tmpdir, "/tmp/qmcrad-test.%ld", (long)getpid());
    mkdir(tmpdir, 0700);
    setvbuf(stdout, NULL, _IONBF, 0);

    test_halton();
    test_scheduler();
    test_bvh();
    test_loader_forms();
    test_loader_errors();
    test_form_factor();
    test_furnace();
    test_determinism();

    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", tmpdir);
    if (system(cmd) != 0) printf("could not remove %s\n", tmpdir);
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
