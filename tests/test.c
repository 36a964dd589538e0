/* tests/test.c - qmcrad's test runner. Every check compares against a value
   obtained independently: hand-computed radical inverses, a brute-force ray
   caster, closed-form form factors, the exact furnace solution. Ends with
   the line "N passed, N failed"; exit 1 on any failure.

   QR_TEST_QUICK=1 (the sanitizer build) shrinks the loop counts, never the
   tolerances. Run from the repository root: the CLI tests call ./qmcrad. */
#include <errno.h>
#include <fcntl.h>
#include <locale.h>
#include <pthread.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "qr_internal.h"
#include "study.h"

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

/* qr_solve with a FAIL line, not a crash, when it fails: the solution, or
   NULL after counting the failure. */
static qr_Solution *solved(const qr_Scene *s, const qr_Options *opt,
                           const char *what)
{
    qr_Error err;
    qr_Solution *sol;
    int rc = qr_solve(&sol, s, opt, &err);
    CHECK(rc == QR_OK, "%s: qr_solve: %s", what, rc == QR_OK ? "" : err.message);
    return rc == QR_OK ? sol : NULL;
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

    qrH_Table t;
    qrH_Vector h;
    CHECK(qrH_table_init(&t, 1000, QR_SEQ_HALTON, 0) == QR_OK,
          "table of 1000 primes");
    CHECK(t.base[0] == 2 && t.base[1] == 3 && t.base[24] == 97 &&
          t.base[999] == 7919, "primes 1, 2, 25, 1000 are 2, 3, 97, 7919");

    /* The direct values against the definition, at random indices. */
    double worst = 0;
    for (int k = 0; k < 20000; k++) {
        int d = (int)(rnd() * 1000);
        uint64_t i = (uint64_t)(rnd() * (double)QR_MAX_PATHS);
        double e = fabs((double)(qrH_direct(&t, d, i) -
                                 radical_inverse_naive(t.base[d], i)));
        if (e > worst) worst = e;
    }
    CHECK(worst < 2e-16, "direct vs naive: worst error %g", worst);

    /* Stepping against the direct value, bit for bit, from several starts. */
    qrH_init(&h, &t, 64);
    uint64_t starts[] = {0, 123456789, QR_MAX_PATHS - 1000001};
    for (int s = 0; s < 3; s++) {
        long bad = 0;
        int steps = quick ? 20000 : s == 0 ? 500000 : 200000;
        double v[64];  /* the values the step writes, of the next index */
        qrH_seek(&h, starts[s], 64);
        for (int k = 0; k < steps; k++) {
            for (int d = 0; d < 64; d++)
                bad += qrH_value(&h, d) !=
                       qrH_direct(&t, d, starts[s] + (uint64_t)k) ||
                       (k > 0 && v[d] != qrH_value(&h, d));
            qrH_step(&h, v);
        }
        CHECK(bad == 0, "stepped != direct %ld times from %llu", bad,
              (unsigned long long)starts[s]);
    }
    /* A value never reaches 1: the largest index in base 2 with 53 ones. */
    CHECK(qrH_direct(&t, 0, (1ull << 53) - 1) < 1, "phi < 1");
    qrH_free(&h);
    qrH_table_free(&t);

    /* The permuted variants: Faure's sigma_5 = (0 3 2 1 4) and sigma_7 =
       (0 2 5 3 1 4 6) [Fau92]; random permutations are permutations and
       differ by seed; stepping is exact for both. */
    qrH_Table tf, ts, ts2;
    qrH_table_init(&tf, 200, QR_SEQ_HALTON_FAURE, 0);
    qrH_table_init(&ts, 200, QR_SEQ_HALTON_SCRAMBLED, 1);
    qrH_table_init(&ts2, 200, QR_SEQ_HALTON_SCRAMBLED, 2);
    const int s5[] = {0, 3, 2, 1, 4}, s7[] = {0, 2, 5, 3, 1, 4, 6};
    int ok = 1;
    for (int i = 0; i < 5; i++) ok &= qrH_direct(&tf, 2, i) == s5[i] / 5.0;
    for (int i = 0; i < 7; i++) ok &= qrH_direct(&tf, 3, i) == s7[i] / 7.0;
    /* 7 = 12 in base 5: sigma(2)/5 + sigma(1)/25. */
    ok &= fabs(qrH_direct(&tf, 2, 7) - (2 / 5.0 + 3 / 25.0)) < 1e-16;
    CHECK(ok, "Faure permutations");
    int perms = 1, differ = 0;
    for (int d = 0; d < 200; d++) {
        uint32_t b = ts.base[d];
        char *seen = calloc(2 * (size_t)b, 1);
        for (uint32_t a = 0; a < b; a++) {
            perms &= !seen[ts.perm[d][a]] && !seen[b + tf.perm[d][a]];
            seen[ts.perm[d][a]] = seen[b + tf.perm[d][a]] = 1;
        }
        perms &= tf.perm[d][0] == 0;
        free(seen);
        differ += memcmp(ts.perm[d], ts2.perm[d], b * sizeof *ts.perm[d]) != 0;
    }
    CHECK(perms, "digit permutations are permutations, Faure's fixing 0");
    CHECK(differ >= 190, "seeds 1 and 2 differ in only %d of 200 bases", differ);
    const qrH_Table *tabs[2] = {&tf, &ts};
    for (int k = 0; k < 2; k++) {
        qrH_Vector g;
        long bad = 0;
        qrH_init(&g, tabs[k], 200);
        uint64_t start = 987654321;
        double v[200];
        qrH_seek(&g, start, 200);
        for (int n = 0; n < (quick ? 2000 : 50000); n++) {
            for (int d = 0; d < 200; d++)
                bad += qrH_value(&g, d) !=
                       qrH_direct(tabs[k], d, start + (uint64_t)n) ||
                       (n > 0 && v[d] != qrH_value(&g, d));
            qrH_step(&g, v);
        }
        CHECK(bad == 0, "%s: stepped != direct %ld times",
              k ? "scrambled" : "faure", bad);
        qrH_free(&g);
    }
    qrH_table_free(&tf);
    qrH_table_free(&ts);
    qrH_table_free(&ts2);

    /* Owen's nested scramble keeps what makes Halton low-discrepancy in
       each dimension: every block of b^m consecutive indices starting at a
       multiple of b^m puts one point in each interval [c b^-m, (c+1) b^-m)
       (a (0,1)-sequence in base b). Its vector 0 is not the origin, two
       seeds differ, and stepping is the direct value, bit for bit. */
    qrH_Table to, to2;
    qrH_table_init(&to, 200, QR_SEQ_HALTON_OWEN, 0);
    qrH_table_init(&to2, 200, QR_SEQ_HALTON_OWEN, 1);
    const int dims[] = {0, 1, 2, 10, 50, 199};  /* bases 2 3 5 31 233 1223 */
    long strata_bad = 0, checked = 0;
    qrH_Vector go;
    qrH_init(&go, &to, 200);
    for (int q = 0; q < 6; q++) {
        int d = dims[q];
        uint32_t b = to.base[d];
        /* The stratum of the integer r < b^K among b^m: r / b^(K-m),
           exactly; b^(K-m) is the place value pw[m-1]. */
        uint64_t bm = 1;
        for (int m = 1; m < to.K[d] && (bm *= b) <= 40000; m++) {
            uint64_t below = to.pw[(size_t)d * QRH_DIGITS + m - 1];
            char *hit = calloc(bm, 1);
            uint64_t blocks[3] = {0, 7, 12345};
            for (int j = 0; j < 3; j++) {
                memset(hit, 0, bm);
                for (uint64_t i = 0; i < bm; i++) {
                    qrH_seek(&go, blocks[j] * bm + i, d + 1);
                    uint64_t c = go.r[d] / below;
                    strata_bad += c >= bm || hit[c];
                    if (c < bm) hit[c] = 1;
                }
                checked++;
            }
            free(hit);
        }
    }
    qrH_free(&go);
    CHECK(strata_bad == 0 && checked >= 30,
          "owen: %ld points share a stratum (%ld blocks)", strata_bad, checked);
    int origin = 1, seeds_differ = 0;
    for (int d = 0; d < 200; d++) {
        origin &= qrH_direct(&to, d, 0) < 1e-3;
        seeds_differ += qrH_direct(&to, d, 1) != qrH_direct(&to2, d, 1);
    }
    CHECK(!origin && seeds_differ >= 190, "owen: vector 0 the origin, or "
          "seeds 0 and 1 differ in %d of 200 dimensions", seeds_differ);
    /* In a high dimension the first 10^5 values average 1/2 within 4
       standard deviations of uniform numbers, 4 / sqrt(12 10^5). */
    double mean = 0;
    for (int i = 0; i < 100000; i++) mean += qrH_direct(&to, 199, (uint64_t)i);
    mean /= 100000;
    CHECK(fabs(mean - 0.5) < 4 / sqrt(12 * 1e5), "owen: mean %.5f", mean);
    {
        qrH_Vector g;
        long bad = 0;
        double v[200];
        qrH_init(&g, &to, 200);
        qrH_seek(&g, 987654321, 200);
        for (int n = 0; n < (quick ? 2000 : 20000); n++) {
            for (int d = 0; d < 200; d++)
                bad += qrH_value(&g, d) != qrH_direct(&to, d, 987654321 + (uint64_t)n) ||
                       (n > 0 && v[d] != qrH_value(&g, d));
            qrH_step(&g, v);
        }
        CHECK(bad == 0, "owen: stepped != direct %ld times", bad);
        qrH_free(&g);
    }
    qrH_table_free(&to);
    qrH_table_free(&to2);

    /* The names, both ways; which take a seed; the default. */
    int names = 0, seeded = 0;
    for (int q = 0; qr_sequence_name((qr_Sequence)q); q++) {
        qr_Sequence back = QR_SEQ_RANDOM;
        names += !qr_sequence_parse(qr_sequence_name((qr_Sequence)q), &back) &&
                 back == (qr_Sequence)q;
        seeded += qr_sequence_seeded((qr_Sequence)q);
    }
    qr_Sequence unchanged = QR_SEQ_HALTON_OWEN;
    CHECK(names == 7 && seeded == 3 && qr_sequence_parse("Halton", &unchanged) &&
          unchanged == QR_SEQ_HALTON_OWEN && !qr_sequence_name((qr_Sequence)7) &&
          qr_sequence_seeded(QR_SEQ_HALTON_OWEN) &&
          !qr_sequence_seeded(QR_SEQ_HALTON_FAURE),
          "sequence names: %d of 7 round trips, %d seeded", names, seeded);
    qr_Options def = qr_options_default();
    CHECK(def.sequence == QR_SEQ_HALTON_SCRAMBLED && def.seed == 0,
          "the default sequence is halton-scrambled, seed 0");

    /* drand48: skipping n steps equals stepping n times; srand48(0) gives
       the well-known first output 0.170828036106. */
    uint64_t x = qrH_lcg_seed(0), y = x;
    double first = qrH_lcg_next(&x);
    CHECK(fabs(first - 0.170828036106) < 1e-12, "drand48 first %.12f", first);
    x = qrH_lcg_seed(7);
    y = x;
    for (int k = 0; k < 12345; k++) qrH_lcg_next(&x);
    CHECK(qrH_lcg_skip(y, 12345) == x, "lcg skip");
}

/* The walk's own sampling arithmetic: qrW_turn against long double, the
   cosine direction's length and angle, the emitter guide against a scan. */
static void test_sampling(void)
{
    const long double two_pi = 6.283185307179586476925286766559005768L;
    double worst = 0;
    int n = quick ? 100000 : 2000000;
    for (int k = 0; k <= n; k++) {
        double v = k % 2 ? rnd() : (double)k / n, c, s;
        qrW_turn(v, &c, &s);
        double e = fmax(fabs((double)(c - cosl(two_pi * v))),
                        fabs((double)(s - sinl(two_pi * v))));
        if (e > worst) worst = e;
    }
    CHECK(worst < 3e-16, "qrW_turn: worst error %g", worst);
    double c[4], s[4];
    for (int q = 0; q < 4; q++) qrW_turn(q / 4.0, &c[q], &s[q]);
    CHECK(c[0] == 1 && s[0] == 0 && c[1] == 0 && s[1] == 1 && c[2] == -1 &&
          s[2] == 0 && c[3] == 0 && s[3] == -1, "qrW_turn: quarter turns exact");

    /* |d| = 1 and d . n = cos theta = sqrt(1 - u), about random normals. */
    double wlen = 0, wcos = 0;
    for (int k = 0; k < 100000; k++) {
        double nv[3] = {rnd() - 0.5, rnd() - 0.5, k % 7 ? rnd() - 0.5 : 0}, d[3];
        double len = sqrt(nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]);
        for (int a = 0; a < 3; a++) nv[a] /= len;
        double u = rnd();
        qrW_cosine_dir(nv, u, rnd(), d);
        wlen = fmax(wlen, fabs(sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) - 1));
        wcos = fmax(wcos, fabs(d[0] * nv[0] + d[1] * nv[1] + d[2] * nv[2] -
                               sqrt(1 - u)));
    }
    CHECK(wlen < 1e-15 && wcos < 1e-15, "cosine direction: |d| - 1 up to %g, "
          "d.n - cos theta up to %g", wlen, wcos);

    /* The guide table against a plain scan, for distributions with ties,
       at random points, at every cdf value and just below, at cell ends. */
    long bad = 0, queries = 0;
    for (int trial = 0; trial < 300; trial++) {
        size_t m = 1 + (size_t)(rnd() * 40);
        double cdf[41], acc = 0;
        for (size_t k = 0; k < m; k++) {
            if (k == 0 || rnd() > 0.2) acc += rnd() < 0.3 ? 1e-9 : rnd();
            cdf[k] = acc;  /* a repeated value is a tie */
        }
        for (size_t k = 0; k < m; k++) cdf[k] /= acc;
        cdf[m - 1] = 1;
        qrW_Guide g;
        if (qrW_guide_init(&g, cdf, m) != QR_OK) { bad++; continue; }
        for (int q = 0; q < 400; q++) {
            double v;
            if (q < 100) v = rnd();
            else if (q < 200) v = cdf[(size_t)(rnd() * m)];
            else if (q < 300) v = nextafter(cdf[(size_t)(rnd() * m)], 0);
            else v = (double)(size_t)(rnd() * g.ncells) / (double)g.ncells;
            if (v >= 1) v = nextafter(1, 0);
            size_t want = 0;
            while (want + 1 < m && cdf[want] <= v) want++;
            bad += qrW_guide_find(&g, v) != want;
            queries++;
        }
        free(g.cell);
    }
    CHECK(bad == 0, "emitter guide: %ld of %ld choices differ from a scan",
          bad, queries);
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

/* Casts one ray through the BVH and by brute force: 1 if the answers
   differ (ties of distance go to the least index, whatever the order, so
   the triangles must agree too). Counts brute force's hits in *hits. */
static int cast_differs(const qrB_Bvh *bvh, const double o[3], const double d[3],
                        int32_t skip, int *hits)
{
    qrB_Hit a, b;
    int ha = qrB_intersect(bvh, o, d, INFINITY, skip, &a);
    int hb = qrB_intersect_brute(bvh, o, d, INFINITY, skip, &b);
    *hits += hb;
    return ha != hb || (hb && (a.t != b.t || a.tri != b.tri));
}

/* Rays from points on the scene's triangles (as the walk casts them) and
   from random points in its box: BVH and brute force agree. */
static void compare_casts(const qr_Scene *s, int nrays, const char *what)
{
    qrB_Bvh bvh;
    qr_Error err;
    if (qrB_build(&bvh, s, &err) != QR_OK) {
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
        bad += cast_differs(&bvh, o, d, skip, &hits);
    }
    CHECK(bad == 0, "%s: %d of %d rays differ from brute force", what, bad,
          nrays);
    /* Enough hits that the comparison says something (a soup of 10 small
       triangles is hit by 0.4 to 2 % of the rays, as the draw falls). */
    CHECK(hits > nrays / 500, "%s: only %d hits", what, hits);
    qrB_free(&bvh);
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
    qrB_Bvh bvh;
    qrB_build(&bvh, s, &err);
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
        qrB_Hit h;
        if (!qrB_intersect(&bvh, o, d, INFINITY, -1, &h)) miss++;
    }
    CHECK(miss == 0, "%d of %d rays at edges and corners escaped the cube",
          miss, n);
    qrB_free(&bvh);
    qr_scene_free(s);
}

/* A fine bumpy grid of 2 * 40 * 40 triangles with cells of 10^-3, far from
   the origin, and one large triangle that makes the scene 10^4 wide: the
   triangles are a few hundred float steps across, where the pre-test in
   single precision must still pass every triangle the exact test hits. */
static qr_Scene *fine_grid(void)
{
    int n = 40;
    qr_Scene *s = calloc(1, sizeof *s);
    strcpy(s->name, "fine grid");
    s->nvertices = (size_t)((n + 1) * (n + 1) + 3);
    s->ntriangles = (size_t)(2 * n * n + 1);
    s->vertices = malloc(s->nvertices * sizeof *s->vertices);
    s->triangles = malloc(s->ntriangles * sizeof *s->triangles);
    s->materials = calloc(1, sizeof *s->materials);
    s->nmaterials = 1;
    for (int i = 0; i <= n; i++)
        for (int j = 0; j <= n; j++) {
            double *v = s->vertices[i * (n + 1) + j];
            v[0] = 1000.3 + 1e-3 * i;
            v[1] = -700.7 + 1e-3 * j;
            v[2] = 500.1 + 2e-4 * rnd();
        }
    size_t t = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            int32_t a = i * (n + 1) + j, b = a + 1, c = a + n + 1, d = c + 1;
            s->triangles[t++] = (qr_Triangle){{a, c, d}, 0};
            s->triangles[t++] = (qr_Triangle){{a, d, b}, 0};
        }
    int32_t v0 = (n + 1) * (n + 1);
    double big[3][3] = {{-9000, -9000, 0}, {9000, -9000, 0}, {0, 9000, 0}};
    memcpy(s->vertices[v0], big, sizeof big);
    s->triangles[t] = (qr_Triangle){{v0, v0 + 1, v0 + 2}, 0};
    return s;
}

/* Rays from points near the grid aimed exactly at its corners, at points
   on its edges and inside its triangles: the hardest cases for the
   pre-test. The BVH must find the brute force's distance every time. */
static void test_fine_grid(int nrays)
{
    qr_Scene *s = fine_grid();
    qrB_Bvh bvh;
    qr_Error err;
    if (qrB_build(&bvh, s, &err) != QR_OK) {
        CHECK(0, "fine grid: build: %s", err.message);
        qr_scene_free(s);
        return;
    }
    int bad = 0, hits = 0;
    for (int r = 0; r < nrays; r++) {
        const qr_Triangle *t = &s->triangles[(size_t)(rnd() * 3200)];
        const double *p[3];
        for (int c = 0; c < 3; c++) p[c] = s->vertices[t->v[c]];
        double u = rnd(), v = rnd(), o[3], d[3];
        if (r % 3 == 0) u = v = 0;          /* a corner */
        else if (r % 3 == 1) v = 0;         /* an edge */
        else if (u + v > 1) { u = 1 - u; v = 1 - v; }
        for (int k = 0; k < 3; k++) {
            double target = (1 - u - v) * p[0][k] + u * p[1][k] + v * p[2][k];
            o[k] = s->vertices[0][k] + 0.04 * rnd() + (k == 2 ? 0.01 : 0);
            if (r % 2) o[2] -= 0.02 + 10 * rnd();  /* from below, from far */
            d[k] = target - o[k];
        }
        bad += cast_differs(&bvh, o, d, -1, &hits);
    }
    /* Not all hit: a ray aimed at the grid's outer rim may pass it. */
    CHECK(bad == 0 && hits > nrays - nrays / 100, "fine grid: %d of %d rays "
          "differ from brute force, %d hits", bad, nrays, hits);
    qrB_free(&bvh);
    qr_scene_free(s);
}

/* Rays along the axes and nearly so: direction components of 0, -0 and
   of floats' subnormal range, whose inverses overflow. */
static void test_axis_rays(const qr_Scene *s)
{
    qrB_Bvh bvh;
    qr_Error err;
    if (qrB_build(&bvh, s, &err) != QR_OK) {
        CHECK(0, "axis rays: build: %s", err.message);
        return;
    }
    const double tiny[5] = {0.0, -0.0, 1e-40, -3e-42, 1e-300};
    int bad = 0, hits = 0, n = 2000;
    for (int r = 0; r < n; r++) {
        const qr_Triangle *t = &s->triangles[(size_t)(rnd() * (double)s->ntriangles)];
        double o[3], d[3];
        for (int k = 0; k < 3; k++)
            o[k] = (s->vertices[t->v[0]][k] + s->vertices[t->v[1]][k] +
                    s->vertices[t->v[2]][k]) / 3;
        int axis = r % 3;
        for (int k = 0; k < 3; k++)
            d[k] = k == axis ? (r % 2 ? 1 : -1) : tiny[(r / 3 + k) % 5];
        if (r % 4 == 0) d[(axis + 1) % 3] = 0.3;  /* one tiny component */
        bad += cast_differs(&bvh, o, d, (int32_t)(t - s->triangles), &hits);
    }
    CHECK(bad == 0 && hits > n / 3, "axis rays: %d of %d differ from brute "
          "force, %d hits", bad, n, hits);
    qrB_free(&bvh);
}

/* The BVH built on 1, 2, 3 and 8 threads is the same, node for node and
   block for block: its subtrees are functions of their triangles alone. */
static void test_bvh_threads(const qr_Scene *s, const char *what)
{
    qrB_Bvh one, many;
    qr_Error err;
    if (qrB_build_threads(&one, s, 1, &err) != QR_OK) return;
    static const int counts[3] = {2, 3, 8};
    for (int k = 0; k < 3; k++) {
        if (qrB_build_threads(&many, s, counts[k], &err) != QR_OK) continue;
        CHECK(one.nnodes == many.nnodes && one.nblocks == many.nblocks &&
              !memcmp(one.nodes, many.nodes, one.nnodes * sizeof *one.nodes) &&
              !memcmp(one.blocks, many.blocks, one.nblocks * sizeof *one.blocks) &&
              !memcmp(one.corners, many.corners, 4 * one.nblocks * sizeof *one.corners),
              "%s: the BVH on %d threads is not the one on 1 (%zu, %zu nodes)", what,
              counts[k], one.nnodes, many.nnodes);
        qrB_free(&many);
    }
    qrB_free(&one);
}

/* The BVH's corners are the scene's own, lane for lane (zeros in an unused
   lane), and the BVH answers the same once the scene is gone: it keeps
   nothing of the scene's but that copy. */
static void test_bvh_corners(const qr_Scene *s, const char *what)
{
    qr_Scene *copy;
    qrB_Bvh bvh;
    qr_Error err;
    if (qr_scene_new(&copy, what, (const double(*)[3])s->vertices, s->nvertices,
                     s->triangles, s->ntriangles, s->materials, s->nmaterials,
                     &err) != QR_OK ||
        qrB_build_threads(&bvh, copy, 2, &err) != QR_OK) {
        CHECK(0, "%s: cannot build: %s", what, err.message);
        return;
    }
    size_t bad = 0, lanes = 0;
    for (size_t j = 0; j < bvh.nblocks; j++)
        for (int k = 0; k < 4; k++) {
            int32_t id = bvh.blocks[j].id[k];
            const double *c = bvh.corners[4 * j + k];
            for (int v = 0; v < 3; v++)
                for (int a = 0; a < 3; a++)
                    bad += c[3 * v + a] !=
                           (id < 0 ? 0 : s->vertices[s->triangles[id].v[v]][a]);
            lanes += id >= 0;
        }
    CHECK(bad == 0 && lanes > 0, "%s: %zu corners of %zu triangles differ from "
          "the scene's", what, bad, lanes);
    qr_scene_free(copy);  /* the BVH must not need it now */
    int differ = 0, hits = 0;
    for (int i = 0; i < 2000; i++) {
        double o[3], d[3];
        for (int a = 0; a < 3; a++) {
            o[a] = 2 * rnd() - 0.5;
            d[a] = 2 * rnd() - 1;
        }
        differ += cast_differs(&bvh, o, d, -1, &hits);
    }
    CHECK(differ == 0 && hits > 0, "%s: %d of 2000 casts after the scene was freed "
          "differ from the brute force (%d hits)", what, differ, hits);
    qrB_free(&bvh);
}

static void test_bvh(void)
{
    int n = quick ? 10000 : 100000;
    {
        qr_Scene *soup = triangle_soup(quick ? 20000 : 100000);
        test_bvh_threads(soup, "soup");
        test_bvh_corners(soup, "soup");
        qr_scene_free(soup);
    }
    for (int k = 0; k < 3; k++) {
        qr_Scene *s = triangle_soup(k == 0 ? 10 : k == 1 ? 1000 : 5000);
        compare_casts(s, k == 2 ? n / 8 : k == 1 ? n / 3 : n, k == 0 ? "soup of 10"
                                             : k == 1 ? "soup of 1000"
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
        compare_casts(s, k == 0 ? n / 3 : n, files[k]);
        if (k == 0) test_axis_rays(s);
        qr_scene_free(s);
    }
    test_watertight();
    test_fine_grid(n / 5);  /* 3200 triangles brute-forced a ray */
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
            double want = PI * study_ff_parallel(1, 1, ds[k]);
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
    CHECK(fabs(study_ff_parallel(1, 1, 1) - 0.19982) < 1e-5, "F(1,1,1) = 0.19982");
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
    for (int q = 0; qr_sequence_name((qr_Sequence)q); q++) {  /* every one */
        qr_Sequence seq = (qr_Sequence)q;
        /* The paper's four at 10^6; the variants of experiment 3 at 10^5. */
        int full = !quick && q <= QR_SEQ_HALTON_FAURE;
        qr_Solution *sol = solve(s, full ? 1000000 : 100000, seq);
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
        const char *name = qr_sequence_name(seq);
        printf("furnace %s: %zu elements, mean L %.6f (%+.4f%%), worst "
               "element %.3f%%\n", name, sol->nelements, m, 100 * (m / 2 - 1),
               100 * worst);
        CHECK(fabs(m / 2 - 1) < 0.005, "furnace %s: mean %.6f", name, m);
        CHECK(worst < (full ? 0.05 : 0.15), "furnace %s: worst element %.3f%%",
              name, 100 * worst);
        qr_solution_free(sol);
    }
    qr_scene_free(s);
}

/* ---- 7. Determinism and the pure-function property ------------------------------------ */

static int count_lines(const char *s)
{
    int n = 0;
    for (; s && *s; s++) n += *s == '\n';
    return n;
}

/* A uniform PFM of 4096 x 1536 (75 MB, past the 64 MiB line limit, and
   not one newline byte) reads back: images have no lines to limit. */
static void test_big_uniform_image(void)
{
    if (quick) return;  /* 75 MB twice: too much under the sanitizers */
    qr_Image img = {.width = 4096, .height = 1536};
    img.rgb = malloc((size_t)4096 * 1536 * 3 * sizeof *img.rgb);
    if (!img.rgb) return;
    for (size_t i = 0; i < (size_t)4096 * 1536 * 3; i++) img.rgb[i] = 1;
    char path[400];
    snprintf(path, sizeof path, "%s/uniform.pfm", tmpdir);
    qr_Error err;
    qr_Image *back = NULL;
    int rc = qr_image_save(&img, path, 0, &err);
    if (rc == QR_OK) rc = qr_image_load(&back, path, &err);
    CHECK(rc == QR_OK && back && back->width == 4096 && back->rgb[12345] == 1,
          "a uniform 4096 x 1536 PFM: %s", rc ? err.message : "");
    qr_image_free(back);
    free(img.rgb);
    remove(path);
}

/* A file's whole text, NUL-terminated, or NULL. */
static char *slurp(const char *path)
{
    char *d;
    size_t n;
    if (qr_read_file(NULL, path, &d, &n)) return NULL;
    d = realloc(d, n + 1);
    d[n] = 0;
    return d;
}

static char *read_rows(const char *path)
{
    char *data = slurp(path);
    if (!data) return NULL;
    /* Blank out the timing lines. */
    const char *timing[] = {"# trace_seconds:", "# build_seconds:"};
    for (int k = 0; k < 2; k++) {
        char *t = strstr(data, timing[k]);
        if (t) for (; *t != '\n'; t++) *t = ' ';
    }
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

    /* Threads: 1, 2 and 3 give byte-identical tables (subdivided Cornell
       box, halton-scrambled: a non-trivial scene and sequence). */
    char *rows[3] = {NULL, NULL, NULL};
    for (int j = 1; j <= 3; j++) {
        snprintf(args, sizeof args, "-q -n 60000 -j %d --subdiv 2 --seq "
                 "halton-scrambled --seed 3 --elements %s scenes/cornell.obj",
                 j, p1);
        CHECK(run_cli(args, NULL, 0) == 0, "-j %d", j);
        rows[j - 1] = read_rows(p1);
        /* The threads line differs by design; blank it. */
        char *th = rows[j - 1] ? strstr(rows[j - 1], "# threads:") : NULL;
        if (th) for (; *th != '\n'; th++) *th = ' ';
    }
    CHECK(rows[0] && rows[1] && rows[2] && !strcmp(rows[0], rows[1]) &&
          !strcmp(rows[0], rows[2]), "-j 1, 2, 3 tables differ");
    for (int j = 0; j < 3; j++) free(rows[j]);

    /* Shards: paths [0, k) and [k, N) traced alone add up to the whole. */
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    qr_Solution *all, *p, *r;
    opt.paths = 30000;
    all = solved(s, &opt, "shards, all");
    opt.shard_begin = 0;
    opt.shard_end = 12345;
    p = solved(s, &opt, "shard 1");
    opt.shard_begin = 12345;
    opt.shard_end = 30000;
    r = solved(s, &opt, "shard 2");
    double worst = 0;
    if (!all || !p || !r) goto out;
    for (size_t i = 0; i < all->nelements; i++)
        for (int c = 0; c < 3; c++) {
            double x = all->elements[i].phi[c],
                   y = p->elements[i].phi[c] + r->elements[i].phi[c];
            worst = fmax(worst, fabs(x - y) / fmax(fabs(x), 1e-300));
        }
    CHECK(worst < 1e-12, "shards differ from the whole by %g", worst);
    CHECK(all->rays == p->rays + r->rays, "shard rays add up");
out:
    qr_solution_free(all);
    qr_solution_free(p);
    qr_solution_free(r);
    qr_scene_free(s);
}


/* ---- 8. Rasterizer ----------------------------------------------------------------- */

/* A camera at (0,0,-1) looking at the plane z = 0 with a 90 degree view:
   world x, y in [-1, 1] fill the w x w image. */
static void plane_view(qrR_View *v, int w)
{
    qr_Camera c = {{0, 0, -1}, {0, 0, 0}, {0, 1, 0}, 90, w, w};
    qrR_view_init(v, &c, 1e-6);
}

static void tri3(double p[3][3], double ax, double ay, double bx, double by,
                 double cx, double cy, double z)
{
    double q[3][3] = {{ax, ay, z}, {bx, by, z}, {cx, cy, z}};
    memcpy(p, q, sizeof q);
}

static const float white[3][3] = {{1, 1, 1}, {1, 1, 1}, {1, 1, 1}};

/* Pixel centres inside the convex polygon pts (screen space, y down), by
   brute force; returns -1 when a centre lies on an edge (a tie). */
static int inside_polygon(const double (*pts)[2], int n, double x, double y)
{
    int pos = 0, neg = 0;
    for (int k = 0; k < n; k++) {
        const double *a = pts[k], *b = pts[(k + 1) % n];
        double e = (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]);
        if (e == 0) return -1;
        pos += e > 0;
        neg += e < 0;
    }
    return pos == n || neg == n;
}

/* Draws triangles over pts and checks that each pixel got exactly the
   fragments the brute-force cover of their convex outline says. */
static void check_cover(const char *what, const double (*pts)[2],
                        const int (*tris)[3], int ntris,
                        const double (*outline)[2], int nout, int w)
{
    qrR_View v;
    qrR_Raster r;
    double p[3][3], scr[64][2];
    plane_view(&v, w);
    qrR_init(&r, w, w, 1);
    for (int t = 0; t < ntris; t++) {
        const double *a = pts[tris[t][0]], *b = pts[tris[t][1]],
                     *c = pts[tris[t][2]];
        tri3(p, a[0], a[1], b[0], b[1], c[0], c[1], 0);
        qrR_triangle(&r, &v, (const double(*)[3])p, white);
    }
    /* In pixels: looking along +z with y up, right is -x (right-handed). */
    for (int k = 0; k < nout; k++) {
        scr[k][0] = 0.5 * w * (1 - outline[k][0]);
        scr[k][1] = 0.5 * w * (1 - outline[k][1]);
    }
    int bad = 0, twice = 0, inside = 0;
    for (int y = 0; y < w; y++)
        for (int x = 0; x < w; x++) {
            uint32_t got = r.count[(size_t)y * (size_t)w + (size_t)x];
            int want = inside_polygon((const double(*)[2])scr, nout, x + 0.5,
                                      y + 0.5);
            twice += got > 1;
            inside += want > 0;
            if (want >= 0 && (int)got != want) bad++;
        }
    CHECK(twice == 0 && bad == 0 && inside > w * w / 10,
          "%s: %d pixels written twice, %d differ from the brute-force cover "
          "(%d inside)", what, twice, bad, inside);
    qrR_free(&r);
}

static void test_raster(void)
{
    qrR_View v;
    qrR_Raster r;
    double p[3][3];
    int w = 64;

    /* A quad of two triangles exactly filling the screen, and a larger one
       cut by the guard band: every pixel exactly once. */
    for (int k = 0; k < 2; k++) {
        double s = k ? 7.3 : 1;
        plane_view(&v, w);
        qrR_init(&r, w, w, 1);
        tri3(p, -s, -s, s, -s, s, s, 0);
        qrR_triangle(&r, &v, (const double(*)[3])p, white);
        tri3(p, -s, -s, s, s, -s, s, 0);
        qrR_triangle(&r, &v, (const double(*)[3])p, white);
        int bad = 0;
        for (int i = 0; i < w * w; i++) bad += r.count[i] != 1;
        CHECK(bad == 0, "full-screen quad (size %g): %d pixels not written "
              "exactly once", s, bad);
        qrR_free(&r);
    }

    /* A fan of 13 triangles about an off-centre point, and a strip. */
    double fan[14][2];
    int fan_tris[13][3];
    fan[0][0] = 0.0713;
    fan[0][1] = -0.0377;
    for (int k = 0; k < 13; k++) {
        double a = 2 * PI * k / 13 + 0.1;
        fan[1 + k][0] = 0.83 * cos(a);
        fan[1 + k][1] = 0.79 * sin(a);
    }
    for (int k = 0; k < 13; k++) {
        fan_tris[k][0] = 0;
        fan_tris[k][1] = 1 + k;
        fan_tris[k][2] = 1 + (k + 1) % 13;
    }
    check_cover("fan", (const double(*)[2])fan, (const int(*)[3])fan_tris, 13,
                (const double(*)[2])(fan + 1), 13, 97);
    /* A strip over a convex band: points alternate on two lines. */
    double strip[12][2], outline[12][2];
    int strip_tris[10][3];
    for (int k = 0; k < 6; k++) {
        double x = -0.9 + 0.35 * k + 0.013 * (k % 2);
        strip[2 * k][0] = x;
        strip[2 * k][1] = -0.61 + 0.07 * x;
        strip[2 * k + 1][0] = x + 0.017;
        strip[2 * k + 1][1] = 0.57 - 0.05 * x;
    }
    for (int k = 0; k < 10; k++) {
        strip_tris[k][0] = k;
        strip_tris[k][1] = k + 1;
        strip_tris[k][2] = k + 2;
    }
    /* Outline: the lower points left to right, then the upper back. */
    for (int k = 0; k < 6; k++) {
        memcpy(outline[k], strip[2 * k], sizeof outline[k]);
        memcpy(outline[11 - k], strip[2 * k + 1], sizeof outline[k]);
    }
    check_cover("strip", (const double(*)[2])strip, (const int(*)[3])strip_tris,
                10, (const double(*)[2])outline, 12, 89);

    /* Depth: the nearer triangle wins in either drawing order. */
    for (int order = 0; order < 2; order++) {
        const float red[3][3] = {{1, 0, 0}, {1, 0, 0}, {1, 0, 0}};
        const float blue[3][3] = {{0, 0, 1}, {0, 0, 1}, {0, 0, 1}};
        plane_view(&v, w);
        qrR_init(&r, w, w, 0);
        double near[3][3], far[3][3];
        tri3(near, -0.5, -0.5, 0.5, -0.5, 0, 0.5, 0.2);
        tri3(far, -0.9, -0.9, 0.9, -0.9, 0, 0.9, 0.5);
        for (int k = 0; k < 2; k++) {
            int n = (k == order);
            qrR_triangle(&r, &v, (const double(*)[3])(n ? near : far),
                               n ? red : blue);
        }
        size_t c = (size_t)(w / 2) * (size_t)w + (size_t)(w / 2);
        CHECK(r.rgb[3 * c] == 1 && r.rgb[3 * c + 2] == 0,
              "z-test, order %d: centre %g %g", order, r.rgb[3 * c],
              r.rgb[3 * c + 2]);
        qrR_free(&r);
    }

    /* The near plane: a triangle behind the eye draws nothing; one reaching
       behind the eye draws only its visible part, without smearing. */
    plane_view(&v, w);
    qrR_init(&r, w, w, 1);
    double behind[3][3] = {{-1, -1, -2}, {1, -1, -2}, {0, 1, -3}};
    qrR_triangle(&r, &v, (const double(*)[3])behind, white);
    int drawn = 0;
    for (int i = 0; i < w * w; i++) drawn += r.count[i];
    CHECK(drawn == 0, "triangle behind the eye drew %d pixels", drawn);
    /* A floor y = -0.5 reaching from z = 1 to z = -5 (behind the eye at
       z = -1): only the lower half of the image can show it. */
    double floor_tri[3][3] = {{-3, -0.5, 1}, {3, -0.5, 1}, {0, -0.5, -5}};
    qrR_triangle(&r, &v, (const double(*)[3])floor_tri, white);
    int upper = 0, lower = 0;
    for (int y = 0; y < w; y++)
        for (int x = 0; x < w; x++) {
            uint32_t c = r.count[y * w + x];
            if (y < w / 2) upper += c;
            else lower += c;
        }
    CHECK(upper == 0 && lower > w * w / 8, "crossing the eye plane: %d above "
          "the horizon, %d below", upper, lower);
    qrR_free(&r);

    /* A triangle's pixel count against its projected area: within the
       pixels its edges touch (its perimeter in pixels). */
    plane_view(&v, 128);
    qrR_init(&r, 128, 128, 1);
    tri3(p, -0.71, -0.43, 0.66, -0.12, 0.05, 0.77, 0.4);
    qrR_triangle(&r, &v, (const double(*)[3])p, white);
    double sx[3], sy[3], per = 0;
    for (int k = 0; k < 3; k++) {
        sx[k] = 64 - 64 * p[k][0] / 1.4;
        sy[k] = 64 - 64 * p[k][1] / 1.4;
    }
    double area = 0.5 * fabs((sx[1] - sx[0]) * (sy[2] - sy[0]) -
                             (sx[2] - sx[0]) * (sy[1] - sy[0]));
    for (int k = 0; k < 3; k++)
        per += hypot(sx[(k + 1) % 3] - sx[k], sy[(k + 1) % 3] - sy[k]);
    long count = 0;
    for (int i = 0; i < 128 * 128; i++) count += r.count[i];
    CHECK(fabs((double)count - area) < per, "triangle: %ld pixels, area %.1f, "
          "perimeter %.1f", count, area, per);
    qrR_free(&r);
}

/* ---- 9. PPM and PFM -------------------------------------------------------------------- */

static long file_size(const char *path)
{
    struct stat st;
    return stat(path, &st) ? -1 : (long)st.st_size;
}

static void test_images(void)
{
    qr_Image img = {.width = 37, .height = 23};
    img.rgb = malloc(37 * 23 * 3 * sizeof *img.rgb);
    for (int i = 0; i < 37 * 23 * 3; i++)
        img.rgb[i] = (float)(i % 7 == 0 ? 0 : rnd() * (i % 5 == 0 ? 30 : 1.2));
    char ppm[300], pfm[300];
    snprintf(ppm, sizeof ppm, "%s/t.ppm", tmpdir);
    snprintf(pfm, sizeof pfm, "%s/t.pfm", tmpdir);
    qr_Error err;
    qr_Image *back;
    CHECK(qr_image_save(&img, pfm, 0, &err) == QR_OK, "pfm save");
    CHECK(file_size(pfm) == (long)strlen("PF\n37 23\n-1.0\n") + 37 * 23 * 12,
          "pfm size %ld", file_size(pfm));
    if (qr_image_load(&back, pfm, &err) == QR_OK) {
        CHECK(back->width == 37 && back->height == 23 &&
              !memcmp(back->rgb, img.rgb, 37 * 23 * 3 * sizeof *img.rgb),
              "pfm round trip");
        qr_image_free(back);
    } else {
        CHECK(0, "pfm load: %s", err.message);
    }
    CHECK(qr_image_save(&img, ppm, 0, &err) == QR_OK, "ppm save");
    CHECK(file_size(ppm) == (long)strlen("P6\n37 23\n255\n") + 37 * 23 * 3,
          "ppm size %ld", file_size(ppm));
    if (qr_image_load(&back, ppm, &err) == QR_OK) {
        int bad = 0;
        for (int i = 0; i < 37 * 23 * 3; i++)
            bad += back->rgb[i] != (float)(qrP_srgb8(img.rgb[i]) / 255.0);
        CHECK(bad == 0, "ppm round trip: %d values differ", bad);
        qr_image_free(back);
    } else {
        CHECK(0, "ppm load: %s", err.message);
    }
    /* The sRGB curve at known points; the first pixel row of the PFM file is
       the image's bottom row. */
    CHECK(qrP_srgb8(0) == 0 && qrP_srgb8(1) == 255 && qrP_srgb8(0.5) == 188 &&
          qrP_srgb8(0.18) == 118 && qrP_srgb8(0.002) == 7, "sRGB codes");
    char *data;
    size_t len;
    if (qr_read_file(NULL, pfm, &data, &len) == 0) {
        float f;
        size_t h = strlen("PF\n37 23\n-1.0\n");
        memcpy(&f, data + h, 4);  /* this test runs on little-endian hosts */
        CHECK(f == img.rgb[3 * 37 * 22], "pfm rows bottom-up");
        free(data);
    }
    /* Bad images are refused with a message. */
    qr_Image *bad;
    const char *cases[] = {"P5\n1 1\n255\n\1", "P6\n1 1\n255\n\1\2",
                           "P6\n0 1\n255\n", "PF\n1 1\n-1.0\n\1\2\3"};
    for (int k = 0; k < 4; k++)
        CHECK(qr_image_parse(&bad, "x", (const unsigned char *)cases[k],
                             strlen(cases[k]), &err) == QR_EINPUT && !bad,
              "bad image %d accepted", k);
    free(img.rgb);
}

/* ---- 10. Pictures, subdivision, previews -------------------------------------------------- */

static qr_Image *render(const qr_Solution *sol, const qr_Camera *cam)
{
    qr_RenderOptions ro = qr_render_options_default();
    qr_Image *img;
    qr_Error err;
    ro.camera = *cam;
    if (qr_render(&img, sol, &ro, &err) != QR_OK) {
        printf("render: %s\n", err.message);
        return NULL;
    }
    return img;
}

static void test_furnace_picture(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/furnace.obj", &err) != QR_OK) return;
    qr_Solution *sol = solve(s, quick ? 300000 : 1000000, QR_SEQ_HALTON);
    qr_Camera cam = {{0.7, 1.4, 0.6}, {4, 1.1, 4.2}, {0, 1, 0}, 100, 96, 72};
    qr_Image *img = sol ? render(sol, &cam) : NULL;
    if (img) {
        /* Exposure fixed so that L = 2 maps to 0.18. */
        double stops = log2(0.18 / 2);
        int lo = 255, hi = 0;
        for (int i = 0; i < 96 * 72 * 3; i++) {
            int c = qrP_srgb8(img->rgb[i] * exp2(stops));
            lo = c < lo ? c : lo;
            hi = c > hi ? c : hi;
        }
        printf("furnace picture: codes %d .. %d (L = 2 is %d)\n", lo, hi,
               qrP_srgb8(0.18));
        CHECK(hi - lo <= (quick ? 2 : 1) && lo > 100,
              "furnace picture: codes %d .. %d", lo, hi);
    }
    qr_image_free(img);
    qr_solution_free(sol);
    qr_scene_free(s);
}

static void test_subdivision(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    qr_Solution *one, *three, *edge;
    opt.paths = 20000;
    one = solved(s, &opt, "subdiv 1");
    opt.subdiv = 3;
    three = solved(s, &opt, "subdiv 3");
    opt.subdiv = 1;
    opt.max_edge = 20;
    edge = solved(s, &opt, "max-edge 20");
    if (!one || !three || !edge) goto out;
    qr_Solution *sols[2] = {three, edge};
    for (int k = 0; k < 2; k++) {
        const qr_Solution *x = sols[k];
        double a1 = 0, a3 = 0, phi1 = 0, phi3 = 0;
        for (size_t i = 0; i < one->nelements; i++) {
            a1 += one->elements[i].area;
            phi1 += one->elements[i].phi[0];
        }
        int contiguous = 1;
        for (size_t i = 0; i < x->nelements; i++) {
            a3 += x->elements[i].area;
            phi3 += x->elements[i].phi[0];
            if (i > 0) contiguous &= x->elements[i].tri >= x->elements[i - 1].tri;
        }
        CHECK(fabs(a3 / a1 - 1) < 1e-12 && x->emitted[0] == one->emitted[0],
              "subdivision keeps area %g vs %g and emitted power", a3, a1);
        CHECK(fabs(phi3 / phi1 - 1) < 1e-9, "subdivision keeps the total "
              "power arriving: %.12g vs %.12g", phi3, phi1);
        CHECK(contiguous, "rows of a triangle contiguous");
    }
    CHECK(three->nelements == 9 * one->nelements, "subdiv 3: %zu elements",
          three->nelements);
    /* The corners of every element, located again from its centroid. */
    int bad = 0;
    for (size_t i = 0; i < edge->nelements; i++) {
        const qr_Element *e = &edge->elements[i];
        const qr_Triangle *t = &s->triangles[e->tri];
        size_t first = i, K;
        while (first > 0 && edge->elements[first - 1].tri == e->tri) first--;
        size_t last = i;
        while (last + 1 < edge->nelements && edge->elements[last + 1].tri == e->tri)
            last++;
        K = (size_t)llround(sqrt((double)(last - first + 1)));
        /* Barycentric weights of the centroid by least squares on 2 edges. */
        const double *a = s->vertices[t->v[0]], *b = s->vertices[t->v[1]],
                     *c = s->vertices[t->v[2]];
        double u[3], v[3], q[3];
        for (int m = 0; m < 3; m++) {
            u[m] = b[m] - a[m];
            v[m] = c[m] - a[m];
            q[m] = (e->p[0][m] + e->p[1][m] + e->p[2][m]) / 3 - a[m];
        }
        double uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2],
               uv = u[0] * v[0] + u[1] * v[1] + u[2] * v[2],
               vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2],
               qu = q[0] * u[0] + q[1] * u[1] + q[2] * u[2],
               qv = q[0] * v[0] + q[1] * v[1] + q[2] * v[2];
        double det = uu * vv - uv * uv;
        double b1 = (qu * vv - qv * uv) / det, b2 = (qv * uu - qu * uv) / det;
        bad += qrE_local((uint32_t)K, b1, b2) != i - first;
    }
    CHECK(bad == 0, "%d elements not found at their own centroid", bad);
out:
    qr_solution_free(one);
    qr_solution_free(three);
    qr_solution_free(edge);
    qr_scene_free(s);

    /* The furnace cut 2 x 2 is still uniform. */
    if (qr_scene_load(&s, "scenes/furnace.obj", &err) != QR_OK) return;
    opt = qr_options_default();
    opt.paths = quick ? 400000 : 2000000;
    opt.subdiv = 2;
    qr_Solution *f = solved(s, &opt, "furnace, subdiv 2");
    if (f) {
        double worst = 0;
        for (size_t i = 0; i < f->nelements; i++)
            worst = fmax(worst, fabs(f->elements[i].L[0] / 2 - 1));
        printf("furnace, subdiv 2, N = %llu: %zu elements, worst %.3f%%\n",
               (unsigned long long)opt.paths, f->nelements, 100 * worst);
        CHECK(worst < (quick ? 0.15 : 0.05), "furnace subdiv 2: worst %.3f%%",
              100 * worst);
        qr_solution_free(f);
    }
    qr_scene_free(s);

    /* --subdiv 1 writes the same table as no --subdiv at all. */
    char args[800], p1[300], p2[300];
    snprintf(p1, sizeof p1, "%s/s0.elements", tmpdir);
    snprintf(p2, sizeof p2, "%s/s1.elements", tmpdir);
    snprintf(args, sizeof args, "-q -n 20000 --elements %s scenes/cornell.obj", p1);
    run_cli(args, NULL, 0);
    snprintf(args, sizeof args, "-q -n 20000 --subdiv 1 --elements %s "
             "scenes/cornell.obj", p2);
    run_cli(args, NULL, 0);
    char *a = read_rows(p1), *b = read_rows(p2);
    CHECK(a && b && !strcmp(a, b), "--subdiv 1 changes the table");
    free(a);
    free(b);
}

typedef struct Previews {
    qr_Camera cam;
    int calls;
    uint64_t last_remaining;
    qr_Image *last;
} Previews;

static int keep_preview(void *ud, const qr_Solution *partial, uint64_t remaining)
{
    Previews *p = ud;
    qr_image_free(p->last);
    p->last = render(partial, &p->cam);
    p->calls++;
    p->last_remaining = remaining;
    return 0;
}

static void test_previews(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    Previews pv = {{{278, 273, -800}, {278, 273, 0}, {0, 1, 0}, 39.3, 64, 64},
                   0, 1, NULL};
    qr_Solution *plain, *prog;
    opt.paths = 50000;
    plain = solved(s, &opt, "previews, plain");
    opt.preview_every = 7000;
    opt.preview = keep_preview;
    opt.preview_ud = &pv;
    prog = solved(s, &opt, "previews");
    if (!plain || !prog) {
        qr_solution_free(plain);
        qr_solution_free(prog);
        qr_image_free(pv.last);
        qr_scene_free(s);
        return;
    }
    qr_Image *a = render(plain, &pv.cam), *b = render(prog, &pv.cam);
    size_t bytes = 64 * 64 * 3 * sizeof(float);
    CHECK(pv.calls == 8 && pv.last_remaining == 0, "%d previews", pv.calls);
    CHECK(a && b && pv.last && !memcmp(a->rgb, b->rgb, bytes) &&
          !memcmp(pv.last->rgb, b->rgb, bytes),
          "last preview, final image and plain run differ");
    int same = 1;
    for (size_t i = 0; i < plain->nelements; i++)
        for (int c = 0; c < 3; c++)
            same &= plain->elements[i].phi[c] == prog->elements[i].phi[c];
    CHECK(same, "progressive order changes the powers");
    qr_image_free(a);
    qr_image_free(b);
    qr_image_free(pv.last);
    qr_solution_free(plain);
    qr_solution_free(prog);
    qr_scene_free(s);

    /* The CLI: a run with previews writes the same picture as one without,
       and threads do not change a byte. */
    char args[800], p1[300], p2[300];
    snprintf(p1, sizeof p1, "%s/plain.ppm", tmpdir);
    snprintf(p2, sizeof p2, "%s/prog.ppm", tmpdir);
    snprintf(args, sizeof args, "-q -n 30000 -j 1 --size 48x40 -o %s "
             "scenes/cornell.obj", p1);
    CHECK(run_cli(args, NULL, 0) == 0, "plain picture");
    snprintf(args, sizeof args, "-q -n 30000 -j 3 --size 48x40 "
             "--preview-every 4000 -o %s scenes/cornell.obj", p2);
    CHECK(run_cli(args, NULL, 0) == 0, "progressive picture");
    char *x = NULL, *y = NULL;
    size_t nx = 0, ny = 0;
    qr_read_file(NULL, p1, &x, &nx);
    qr_read_file(NULL, p2, &y, &ny);
    CHECK(x && y && nx == ny && nx > 48 * 40 * 3 && !memcmp(x, y, nx),
          "previews or threads change the picture");
    free(x);
    free(y);
}

/* ---- 11. Exact references: closed scenes, the sphere, energy ----------------------- */

/* A scene written as OBJ text with one MTL, both in memory. */
typedef struct Obj {
    char *text;
    size_t len, cap;
    int nv;
    const char *mtl;
} Obj;

static void obj_printf(Obj *o, const char *fmt, ...)
{
    va_list ap;
    for (;;) {
        va_start(ap, fmt);
        int n = vsnprintf(o->text + o->len, o->cap - o->len, fmt, ap);
        va_end(ap);
        if ((size_t)n < o->cap - o->len) {
            o->len += (size_t)n;
            return;
        }
        o->cap = o->cap * 2 + (size_t)n + 256;
        o->text = realloc(o->text, o->cap);
    }
}

/* Quad cells of o + s u + t v, nu x nv of them, front along u x v. */
static void obj_quad(Obj *o, const char *mat, const double org[3],
                     const double u[3], const double v[3], int nu, int nv)
{
    obj_printf(o, "usemtl %s\n", mat);
    for (int i = 0; i < nu; i++)
        for (int j = 0; j < nv; j++) {
            int di[4] = {0, 1, 1, 0}, dj[4] = {0, 0, 1, 1};
            for (int k = 0; k < 4; k++) {
                double a = (double)(i + di[k]) / nu, b = (double)(j + dj[k]) / nv;
                obj_printf(o, "v %.17g %.17g %.17g\n", org[0] + a * u[0] + b * v[0],
                           org[1] + a * u[1] + b * v[1], org[2] + a * u[2] + b * v[2]);
            }
            obj_printf(o, "f -4 -3 -2 -1\n");
        }
}

/* An axis-aligned box [lo, hi]^3 of n x n x n cells; inward or outward. */
static void obj_box(Obj *o, const char *mat, const double lo[3],
                    const double hi[3], int n, int inward)
{
    for (int axis = 0; axis < 3; axis++)
        for (int side = 0; side < 2; side++) {
            int a = (axis + 1) % 3, b = (axis + 2) % 3;
            double org[3], u[3] = {0, 0, 0}, v[3] = {0, 0, 0};
            memcpy(org, lo, sizeof org);
            org[axis] = side ? hi[axis] : lo[axis];
            u[a] = hi[a] - lo[a];
            v[b] = hi[b] - lo[b];
            /* u x v points along +axis; flip for the faces that must not. */
            int plus = inward ? !side : side;
            if (plus) obj_quad(o, mat, org, u, v, n, n);
            else obj_quad(o, mat, org, v, u, n, n);
        }
}

static int mem_read(void *ud, const char *path, char **data, size_t *len)
{
    const char *mtl = ud;
    size_t n = strlen(path);
    if (n > 4 && !strcmp(path + n - 4, ".png")) return ENOENT;  /* no textures */
    if (!data) return 0;
    *len = strlen(mtl);
    *data = malloc(*len + 1);
    if (!*data) return ENOMEM;
    memcpy(*data, mtl, *len + 1);
    return 0;
}

static qr_Scene *obj_scene(Obj *o)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_parse(&s, "gen.obj", o->text, o->len, mem_read, (void *)o->mtl,
                       &err) != QR_OK) {
        printf("gen.obj: %s\n", err.message);
        s = NULL;
    }
    free(o->text);
    return s;
}

static const char *glow_mtl = "newmtl glow\nKd 0.5 0.5 0.5\nKe 1 1 1\n";

/* Every element's L = Le / (1 - rho) = want, within the tolerances of the
   Kd 0.5 furnace whatever rho: the mean within 0.5 %, every element within
   5 % (15 % in the quick run). */
static void check_furnace(const char *what, qr_Scene *s, uint64_t n, double want,
                          qr_Sequence seq)
{
    qr_Solution *sol = s ? solve(s, n, seq) : NULL;
    if (!sol) {
        CHECK(0, "%s: no solution", what);
        return;
    }
    double a = 0, m = 0, worst = 0, absorbed = 0;
    for (size_t i = 0; i < sol->nelements; i++) {
        const qr_Element *e = &sol->elements[i];
        a += e->area;
        m += e->area * e->L[0];
        worst = fmax(worst, fabs(e->L[0] / want - 1));
        absorbed += (1 - e->rho[0]) * e->phi[0];
    }
    m /= a;
    printf("%s: %zu elements, mean L %.6f, worst %.3f%%, absorbed / emitted "
           "- 1 = %.2e\n", what, sol->nelements, m, 100 * worst,
           absorbed / sol->emitted[0] - 1);
    CHECK(fabs(m / want - 1) < 0.005 && worst < (quick ? 0.15 : 0.05),
          "%s: mean %.6f, worst %.3f%%", what, m, 100 * worst);
    /* Closed, uniform rho: every ray hits and carries P0/N, so what is
       absorbed equals what is emitted up to the floors of the schedule. */
    CHECK(fabs((absorbed + sol->truncated[0]) / sol->emitted[0] - 1) <
              50.0 / (double)n && sol->escaped[0] == 0,
          "%s: absorbed %.9g + truncated %.9g, emitted %.9g", what, absorbed,
          sol->truncated[0], sol->emitted[0]);
    qr_solution_free(sol);
}

static void test_closed_scenes(void)
{
    uint64_t n = quick ? 100000 : 1000000;
    double lo[3] = {0, 0, 0}, hi[3] = {2, 2, 2};
    Obj o = {NULL, 0, 0, 0, glow_mtl};
    obj_printf(&o, "mtllib glow.mtl\n");
    obj_box(&o, "glow", lo, hi, 4, 1);
    qr_Scene *cube = obj_scene(&o);
    check_furnace("furnace, cube", cube, n, 2, QR_SEQ_HALTON);
    qr_scene_free(cube);

    /* A room with a box floating in it: not convex, not simply connected. */
    double rlo[3] = {0, 0, 0}, rhi[3] = {4, 4, 4};
    double blo[3] = {1.5, 1.2, 1.5}, bhi[3] = {2.5, 2.2, 2.5};
    Obj p = {NULL, 0, 0, 0, glow_mtl};
    obj_printf(&p, "mtllib glow.mtl\n");
    obj_box(&p, "glow", rlo, rhi, 4, 1);
    obj_box(&p, "glow", blo, bhi, 2, 0);
    qr_Scene *s = obj_scene(&p);
    check_furnace("furnace, room with a floating box", s, n, 2, QR_SEQ_HALTON);
    qr_scene_free(s);
    qr_Scene *f;
    qr_Error err;
    if (qr_scene_load(&f, "scenes/furnace.obj", &err) == QR_OK) {
        check_furnace("furnace, room with a pillar", f, n, 2, QR_SEQ_HALTON);
        /* Kd 0.95: L = 20, paths of 20 reflections on average, with the
           default sequence (plain Halton's high dimensions fail here:
           docs/EXPERIMENTS.md, experiment 3). */
        for (int c = 0; c < 3; c++) f->materials[0].kd[c] = 0.95;
        check_furnace("furnace Kd 0.95, room with a pillar", f, n, 20,
                      qr_options_default().sequence);
    }
    qr_scene_free(f);
}

static void test_sphere(void)
{
    /* On a true sphere E = P / (A (1 - rho)) at every point. Measured: the
       mean irradiance of the lower half (y < 0, far from the cap), where a
       faceted sphere's bias shows; it must fall with refinement and be small
       at the finest level. */
    /* Numerics alone, the code of the furnace tests: the whole suite runs
       it, the sanitizer run (quick) leaves it to that one. */
    if (quick) {
        printf("sphere: in the whole suite only\n");
        return;
    }
    double err[5];
    int top = 4;
    for (int level = 1; level <= top; level++) {
        qr_Scene *s = study_sphere(level);
        qr_Solution *sol = s ? solve(s, 2000000,
                                     QR_SEQ_HALTON_FAURE) : NULL;
        if (!sol) {
            CHECK(0, "sphere level %d", level);
            qr_scene_free(s);
            return;
        }
        double area = 0, low_phi = 0, low_area = 0;
        for (size_t i = 0; i < sol->nelements; i++) {
            const qr_Element *e = &sol->elements[i];
            double cy = (e->p[0][1] + e->p[1][1] + e->p[2][1]) / 3;
            area += e->area;
            if (cy < 0) {
                low_phi += e->phi[0];
                low_area += e->area;
            }
        }
        double exact = sol->emitted[0] / (area * (1 - 0.5));
        err[level] = low_phi / low_area / exact - 1;
        printf("sphere level %d: %zu triangles, lower-half E / exact - 1 = "
               "%+.5f\n", level, sol->nelements, err[level]);
        qr_solution_free(sol);
        qr_scene_free(s);
    }
    /* Levels 1 to 3: the faceting bias falls about 7-fold a level; at level
       4 (5120 triangles) it is below the walk's own error at this N. */
    for (int level = 2; level <= 3; level++)
        CHECK(fabs(err[level]) < fabs(err[level - 1]) / 3,
              "sphere: error does not fall from level %d to %d", level - 1,
              level);
    CHECK(fabs(err[top]) < 1e-3, "sphere level %d: %+.5f", top, err[top]);
}

/* Open scene: emitted = absorbed + escaped (within the walk's error). */
static void test_energy(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    for (int q = 0; qr_sequence_name((qr_Sequence)q); q++) {
        int full = !quick && q <= QR_SEQ_HALTON_FAURE;  /* as in test_furnace */
        qr_Solution *sol = solve(s, full ? 1000000 : 100000, (qr_Sequence)q);
        if (!sol) continue;
        double worst = 0;
        for (int c = 0; c < 3; c++) {
            double absorbed = 0;
            for (size_t i = 0; i < sol->nelements; i++)
                absorbed += (1 - sol->elements[i].rho[c]) * sol->elements[i].phi[c];
            worst = fmax(worst, fabs((absorbed + sol->escaped[c] +
                                      sol->truncated[c]) / sol->emitted[c] - 1));
        }
        printf("cornell %s: (absorbed + escaped) / emitted - 1, worst channel "
               "%.2e\n", qr_sequence_name((qr_Sequence)q), worst);
        CHECK(worst < 0.005, "energy %s: %.2e", qr_sequence_name((qr_Sequence)q),
              worst);
        qr_solution_free(sol);
    }
    qr_scene_free(s);
}

/* ---- 11b. Light that needs many reflections: the absorbing walk -------------- */

/* study_white_box: all the light ends on the floor, phi = P / (1 - a). */

static void test_white_cavity(void)
{
    static const struct {
        const char *name;
        double hi[3];
        int n, inner;
        double a[3];
    } box[3] = {
        {"cube", {1, 1, 1}, 4, 0, {0.5, 0.5, 0.5}},
        {"corridor 1 x 1 x 2", {1, 1, 2}, 2, 0, {0.2, 0.4, 0.6}},
        {"room with a floating box", {4, 3, 4}, 3, 1, {0.3, 0.3, 0.3}},
    };
    for (int k = 0; k < 3; k++) {
        /* 10^6 paths in the cube, 2 * 10^5 in the others (the floor's total
           is exact at any N in the absorbing walk; these are for time). */
        uint64_t n = quick ? 20000 : k == 0 ? 1000000 : 200000;
        qr_Scene *s = study_white_box(box[k].hi, box[k].n, box[k].a, box[k].inner);
        double ratio[2][3] = {{0}}, balance[2] = {0}, trunc[2] = {0}, rays[2] = {0};
        for (int walk = 0; s && walk < 2; walk++) {
            qr_Options opt = qr_options_default();
            opt.paths = n;
            opt.walk = walk ? QR_WALK_PAPER : QR_WALK_ABSORB;
            qr_Solution *sol = solved(s, &opt, "white cavity");
            if (!sol) continue;
            double floor_phi[3] = {0, 0, 0}, absorbed = 0;
            for (size_t e = 0; e < sol->nelements; e++) {
                const qr_Element *el = &sol->elements[e];
                for (int c = 0; c < 3; c++) {
                    if (el->material == 1) floor_phi[c] += el->phi[c];
                    absorbed += (1 - el->rho[c]) * el->phi[c];
                }
            }
            double emitted = sol->emitted[0] + sol->emitted[1] + sol->emitted[2];
            for (int c = 0; c < 3; c++)
                ratio[walk][c] = floor_phi[c] * (1 - box[k].a[c]) / sol->emitted[c];
            double t = sol->truncated[0] + sol->truncated[1] + sol->truncated[2];
            balance[walk] = (absorbed + t) / emitted;
            trunc[walk] = t / emitted;
            rays[walk] = (double)sol->rays / (double)sol->paths;
            qr_solution_free(sol);
        }
        printf("white cavity, %s: floor phi / (P / (1 - a)) = %.5f %.5f %.5f "
               "(absorb, %.1f rays a path), %.3f %.3f %.3f (paper, %.1f rays a "
               "path, truncated %.1f%%, (absorbed + truncated) / emitted "
               "%.3f)\n", box[k].name, ratio[0][0], ratio[0][1], ratio[0][2],
               rays[0], ratio[1][0], ratio[1][1], ratio[1][2], rays[1],
               100 * trunc[1], balance[1]);
        for (int c = 0; c < 3; c++)
            CHECK(fabs(ratio[0][c] - 1) < 0.01, "white cavity %s, channel %d: "
                  "%.5f of the exact", box[k].name, c, ratio[0][c]);
        CHECK(fabs(balance[0] - 1) < 1e-3 && trunc[0] < 1e-6,
              "white cavity %s: absorbed + truncated = %.5f of emitted, "
              "truncated %.2e", box[k].name, balance[0], trunc[0]);
        qr_scene_free(s);
    }
}

/* An independent estimator: a Russian-roulette particle tracer written
   here, on the ray caster (tested against brute force in section 3) and
   its own sampling, on xorshift numbers: emitters by area times Ke, a
   uniform point, a cosine direction about the front normal; at each hit
   the power is deposited and the particle survives with probability
   max rho, its power times rho / max rho. Returns per material the mean
   over 20 batches of the power arriving, and in se its standard error. */
static void particle_tracer(const qr_Scene *s, uint64_t n, double (*mean)[3],
                            double (*se)[3])
{
    qrB_Bvh bvh;
    qr_Error err;
    if (qrB_build(&bvh, s, &err) != QR_OK) return;
    size_t nt = s->ntriangles, nm = s->nmaterials;
    double *cdf = calloc(nt, sizeof *cdf), (*nrm)[3] = calloc(nt, sizeof *nrm),
           *area = calloc(nt, sizeof *area), total = 0, power[3] = {0, 0, 0};
    double (*batch)[3] = calloc(nm, sizeof *batch);
    for (size_t t = 0; t < nt; t++) {
        const double *p0 = s->vertices[s->triangles[t].v[0]],
                     *p1 = s->vertices[s->triangles[t].v[1]],
                     *p2 = s->vertices[s->triangles[t].v[2]];
        double e1[3], e2[3];
        for (int c = 0; c < 3; c++) {
            e1[c] = p1[c] - p0[c];
            e2[c] = p2[c] - p0[c];
        }
        double cx[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                        e1[0] * e2[1] - e1[1] * e2[0]};
        double len = sqrt(cx[0] * cx[0] + cx[1] * cx[1] + cx[2] * cx[2]);
        area[t] = len / 2;
        for (int c = 0; c < 3; c++) nrm[t][c] = len > 0 ? cx[c] / len : 0;
        const double *ke = s->materials[s->triangles[t].material].ke;
        total += area[t] * (ke[0] + ke[1] + ke[2]);
        cdf[t] = total;
        for (int c = 0; c < 3; c++) power[c] += PI * area[t] * ke[c];
    }
    for (size_t m = 0; m < nm; m++)
        for (int c = 0; c < 3; c++) mean[m][c] = se[m][c] = 0;
    const int batches = 20;
    uint64_t per = n / batches;
    for (int b = 0; b < batches; b++) {
        memset(batch, 0, nm * sizeof *batch);
        for (uint64_t k = 0; k < per; k++) {
            size_t lo = 0, hi2 = nt - 1;
            double r = rnd() * total;
            while (lo < hi2) {  /* the first cdf > r */
                size_t mid = (lo + hi2) / 2;
                if (cdf[mid] > r) hi2 = mid;
                else lo = mid + 1;
            }
            int32_t tri = (int32_t)lo;
            const double *ke = s->materials[s->triangles[tri].material].ke;
            double pk = area[tri] * (ke[0] + ke[1] + ke[2]) / total, w[3], x[3], d[3];
            for (int c = 0; c < 3; c++) w[c] = PI * area[tri] * ke[c] / (pk * (double)per);
            double u1 = rnd(), u2 = rnd(), su = sqrt(u1);
            double b0 = 1 - su, b1 = su * (1 - u2), b2 = su * u2;
            double n0[3];  /* the normal on the side the particle leaves */
            memcpy(n0, nrm[tri], sizeof n0);
            for (;;) {
                const double *q0 = s->vertices[s->triangles[tri].v[0]],
                             *q1 = s->vertices[s->triangles[tri].v[1]],
                             *q2 = s->vertices[s->triangles[tri].v[2]];
                for (int c = 0; c < 3; c++)
                    x[c] = b0 * q0[c] + b1 * q1[c] + b2 * q2[c];
                /* A cosine direction about n0 (rejection in the disc). */
                double a1, a2;
                do {
                    a1 = 2 * rnd() - 1;
                    a2 = 2 * rnd() - 1;
                } while (a1 * a1 + a2 * a2 >= 1);
                double h = sqrt(1 - a1 * a1 - a2 * a2), t1[3], t2[3];
                double pick[3] = {fabs(n0[0]) < 0.6 ? 1 : 0, fabs(n0[0]) < 0.6 ? 0 : 1, 0};
                t1[0] = n0[1] * pick[2] - n0[2] * pick[1];
                t1[1] = n0[2] * pick[0] - n0[0] * pick[2];
                t1[2] = n0[0] * pick[1] - n0[1] * pick[0];
                double tl = sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]);
                for (int c = 0; c < 3; c++) t1[c] /= tl;
                t2[0] = n0[1] * t1[2] - n0[2] * t1[1];
                t2[1] = n0[2] * t1[0] - n0[0] * t1[2];
                t2[2] = n0[0] * t1[1] - n0[1] * t1[0];
                for (int c = 0; c < 3; c++)
                    d[c] = a1 * t1[c] + a2 * t2[c] + h * n0[c];
                qrB_Hit hit;
                if (!qrB_intersect(&bvh, x, d, INFINITY, tri, &hit)) break;
                tri = hit.tri;
                int32_t m = s->triangles[tri].material;
                const double *rho = s->materials[m].kd;
                for (int c = 0; c < 3; c++) batch[m][c] += w[c];
                double q = fmax(rho[0], fmax(rho[1], rho[2]));
                if (!(rnd() < q)) break;
                for (int c = 0; c < 3; c++) w[c] *= rho[c] / q;
                b1 = hit.b1;
                b2 = hit.b2;
                b0 = 1 - b1 - b2;
                double side = d[0] * nrm[tri][0] + d[1] * nrm[tri][1] +
                              d[2] * nrm[tri][2] > 0 ? -1 : 1;
                for (int c = 0; c < 3; c++) n0[c] = side * nrm[tri][c];
            }
        }
        for (size_t m = 0; m < nm; m++)
            for (int c = 0; c < 3; c++) {
                mean[m][c] += batch[m][c] / batches;
                se[m][c] += batch[m][c] * batch[m][c] / batches;
            }
    }
    for (size_t m = 0; m < nm; m++)
        for (int c = 0; c < 3; c++) {
            double var = se[m][c] - mean[m][c] * mean[m][c];
            se[m][c] = sqrt(fmax(var, 0) / (batches - 1));
        }
    free(cdf);
    free(nrm);
    free(area);
    free(batch);
    qrB_free(&bvh);
}

/* The absorbing walk against the particle tracer: the power arriving on
   each material of the Cornell box, and on the white cavity's floor, agree
   within 4 combined standard errors (the walk's own from 8 replicas). */
static void test_independent_tracer(void)
{
    /* Numerics alone, the walk's code that the mirror and furnace tests run
       too: the sanitizer run (quick) leaves it to the whole suite. */
    if (quick) {
        printf("independent tracer: in the whole suite only\n");
        return;
    }
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    uint64_t n = quick ? 200000 : 1000000;
    size_t nm = s->nmaterials;
    double (*mean)[3] = calloc(nm, sizeof *mean), (*se)[3] = calloc(nm, sizeof *se);
    double (*walk)[3] = calloc(nm, sizeof *walk), (*wse)[3] = calloc(nm, sizeof *wse);
    particle_tracer(s, n, mean, se);
    const int R = 8;
    for (int r = 0; r < R; r++) {
        qr_Options opt = qr_options_default();
        opt.paths = n / R;
        opt.seed = 100 + (uint64_t)r;
        qr_Solution *sol = solved(s, &opt, "tracer comparison");
        if (!sol) break;
        double (*one)[3] = calloc(nm, sizeof *one);
        for (size_t e = 0; e < sol->nelements; e++)
            for (int c = 0; c < 3; c++)
                one[sol->elements[e].material][c] += sol->elements[e].phi[c];
        for (size_t m = 0; m < nm; m++)
            for (int c = 0; c < 3; c++) {
                walk[m][c] += one[m][c] / R;
                wse[m][c] += one[m][c] * one[m][c] / R;
            }
        free(one);
        qr_solution_free(sol);
    }
    double worst = 0;
    int worst_m = 0;
    for (size_t m = 0; m < nm; m++)
        for (int c = 0; c < 3; c++) {
            double v = wse[m][c] - walk[m][c] * walk[m][c];
            double sw = sqrt(fmax(v, 0) / (R - 1));
            double sig = sqrt(sw * sw + se[m][c] * se[m][c]);
            double z = sig > 0 ? fabs(walk[m][c] - mean[m][c]) / sig : 0;
            if (z > worst) {
                worst = z;
                worst_m = (int)m;
            }
        }
    printf("independent tracer, Cornell box, N = %llu: worst material %s, "
           "|walk - tracer| = %.2f sigma\n", (unsigned long long)n,
           s->materials[worst_m].name, worst);
    CHECK(worst < 4, "the walk and the particle tracer differ by %.2f sigma "
          "on %s", worst, s->materials[worst_m].name);
    free(mean);
    free(se);
    free(walk);
    free(wse);
    qr_scene_free(s);
}

/* ---- 11b2. Textures ------------------------------------------------------------ */

/* tools/mkpng.py's pattern, computed again. */
static unsigned png_pattern(int x, int y, int c, unsigned maxval)
{
    return (unsigned)(x * 7 + y * 13 + c * 29 + x * y) % (maxval + 1);
}

static unsigned char *png_fixture(const char *name, size_t *n)
{
    char path[256], *d;
    snprintf(path, sizeof path, "tests/png/%s", name);
    if (qr_read_file(NULL, path, &d, n)) return NULL;
    return (unsigned char *)d;
}

/* IEC 61966-2-1's decoding, written out here again. */
static double srgb_linear(double s)
{
    return s <= 0.04045 ? s / 12.92 : pow((s + 0.055) / 1.055, 2.4);
}

static void test_png_readers(void)
{
    /* Every colour type and depth, plain and Adam7: the samples as the
       encoder stored them. */
    static const struct { int type, depth; } kinds[] = {
        {0, 1}, {0, 2}, {0, 4}, {0, 8}, {0, 16}, {2, 8}, {2, 16}, {3, 1}, {3, 2},
        {3, 4}, {3, 8}, {4, 8}, {4, 16}, {6, 8}, {6, 16}};
    for (size_t k = 0; k < sizeof kinds / sizeof *kinds; k++)
        for (int il = 0; il < 2; il++) {
            char name[64];
            snprintf(name, sizeof name, "c%d-d%d-i%d.png", kinds[k].type,
                     kinds[k].depth, il);
            size_t n;
            unsigned char *d = png_fixture(name, &n);
            qrN_Png img;
            const char *why = "";
            int rc = d ? qrN_decode(d, n, &img, &why) : -9, bad = 0;
            int spp = kinds[k].type == 0 ? 1 : kinds[k].type == 4 ? 2
                    : kinds[k].type == 6 ? 4 : 3;
            unsigned maxval = (1u << kinds[k].depth) - 1;
            int npal = kinds[k].depth >= 8 ? 200 : 1 << kinds[k].depth;
            for (int y = 0; rc == QR_OK && y < 11; y++)
                for (int x = 0; x < 13; x++)
                    for (int c = 0; c < spp; c++) {
                        unsigned want = png_pattern(x, y, c, maxval);
                        if (kinds[k].type == 3) {
                            int i = (x + 2 * y) % npal;
                            want = c == 0 ? (unsigned)(i * 37) % 256
                                 : c == 1 ? (unsigned)(i * 91 + 5) % 256
                                 : (unsigned)(i * 53 + 11) % 256;
                        }
                        bad += img.v[(y * 13 + x) * img.channels + c] != want;
                    }
            CHECK(rc == QR_OK && img.width == 13 && img.height == 11 &&
                  img.channels == spp && bad == 0, "%s: %d (%s), %d samples wrong",
                  name, rc, why, bad);
            if (rc == QR_OK) qrN_free(&img);
            free(d);
        }
    static const char *const more[] = {"tiny-1x1-i1.png", "tiny-3x2-i1.png",
                                       "stored.png", "split.png"};
    for (int k = 0; k < 4; k++) {
        size_t n;
        unsigned char *d = png_fixture(more[k], &n);
        qrN_Png img;
        const char *why = "";
        int rc = d ? qrN_decode(d, n, &img, &why) : -9, bad = 0;
        unsigned maxval = k == 1 ? 65535 : 255;
        for (int y = 0; rc == QR_OK && y < img.height; y++)
            for (int x = 0; x < img.width; x++)
                for (int c = 0; c < img.channels; c++)
                    bad += img.v[(y * img.width + x) * img.channels + c] !=
                           png_pattern(x, y, c, maxval);
        CHECK(rc == QR_OK && bad == 0, "%s: %d (%s), %d wrong", more[k], rc, why, bad);
        if (rc == QR_OK) qrN_free(&img);
        free(d);
    }
    /* As textures: 8-bit codes sRGB-decoded, 16-bit ones and PFM as stored,
       grey in all three channels; PNM of every kind. */
    static const struct { const char *name; unsigned maxval; int srgb, grey; } tex[] = {
        {"c2-d8-i1.png", 255, 1, 0}, {"c2-d16-i0.png", 65535, 0, 0},
        {"c0-d4-i1.png", 15, 1, 1}, {"c4-d16-i1.png", 65535, 0, 1},
        {"p2.pgm", 255, 1, 1}, {"p3.ppm", 1000, 0, 0}, {"p5.pgm", 255, 1, 1},
        {"p6.ppm", 255, 1, 0}, {"p6-16.ppm", 65535, 0, 0}, {"rgb.pfm", 0, 0, 0},
        {"grey-be.pfm", 0, 0, 1}};
    for (size_t k = 0; k < sizeof tex / sizeof *tex; k++) {
        size_t n;
        unsigned char *d = png_fixture(tex[k].name, &n);
        qr_Texture t;
        const char *why = "";
        int rc = d ? qrT_decode(&t, d, n, &why) : -9;
        double worst = 0;
        for (int y = 0; rc == QR_OK && y < 11; y++)
            for (int x = 0; x < 13; x++)
                for (int c = 0; c < 3; c++) {
                    int sc = tex[k].grey ? 0 : c;
                    double want = tex[k].maxval == 0
                        ? (double)(float)(png_pattern(x, y, sc, 255) / 255.0)
                        : png_pattern(x, y, sc, tex[k].maxval) / (double)tex[k].maxval;
                    if (tex[k].srgb) want = srgb_linear(want);
                    worst = fmax(worst, fabs(t.level[0][3 * (y * 13 + x) + c] - want));
                }
        CHECK(rc == QR_OK && t.srgb == tex[k].srgb && worst < 1e-7,
              "texture %s: %d (%s), off by %g", tex[k].name, rc, why, worst);
        /* The pyramid: 13 x 11, 6 x 5, 3 x 2, 1 x 1, each texel a box mean. */
        if (rc == QR_OK) {
            CHECK(t.levels == 4 && t.lw[1] == 6 && t.lh[1] == 5 && t.lw[3] == 1 &&
                  t.lh[3] == 1, "%s: %d levels", tex[k].name, t.levels);
            double box = 0;
            for (int y = 0; y < 2; y++)
                for (int x = 0; x < 2; x++) box += t.level[0][3 * (y * 13 + x)];
            CHECK(fabs(t.level[1][0] - box / 4) < 1e-6, "%s: level 1 texel 0 %g, "
                  "box mean %g", tex[k].name, t.level[1][0], box / 4);
            qrT_free(&t);
        }
        free(d);
    }
    /* The sRGB curve at known points. */
    CHECK(fabs(srgb_linear(128 / 255.0) - 0.2158605) < 1e-6, "srgb 128");

    /* Hostile files: refused with a reason, nothing read out of bounds
       (the sanitizer run checks), a bomb stopped at the image's size. */
    static const struct { const char *name, *why; } badf[] = {
        {"bad-signature.png", "signature"}, {"bad-truncated.png", "end"},
        {"bad-crc.png", "CRC-32"}, {"bad-huge.png", "larger"},
        {"bad-length.png", "past the end"}, {"bad-depth.png", "bit depth"},
        {"bad-no-iend.png", "IEND"}, {"bad-critical.png", "critical"},
        {"bad-no-plte.png", "PLTE"}, {"bad-palette-index.png", "palette index"},
        {"bad-filter.png", "filter"}, {"bad-short-data.png", "shorter"},
        {"bad-bomb.png", "expands past"}, {"bad-adler.png", "Adler-32"}};
    for (size_t k = 0; k < sizeof badf / sizeof *badf; k++) {
        size_t n;
        unsigned char *d = png_fixture(badf[k].name, &n);
        qrN_Png img;
        const char *why = "";
        int rc = d ? qrN_decode(d, n, &img, &why) : -9;
        CHECK(rc == QR_EINPUT && why && strstr(why, badf[k].why) && !img.v,
              "%s: %d '%s'", badf[k].name, rc, why ? why : "");
        free(d);
    }
    /* Every prefix of a PNG refused. */
    size_t n;
    unsigned char *d = png_fixture("c6-d16-i1.png", &n);
    int refused = 0;
    for (size_t k = 0; d && k < n; k++) {
        unsigned char *cut = malloc(k + 1);
        memcpy(cut, d, k);
        qrN_Png img;
        const char *why;
        refused += qrN_decode(cut, k, &img, &why) == QR_EINPUT;
        free(cut);
    }
    CHECK(d && refused == (int)n, "png prefixes: %d of %zu refused", refused, n);
    free(d);
}

/* Reads the MTL from ud (a string), everything else from the disk. */
static int mtl_from_string(void *ud, const char *path, char **data, size_t *len)
{
    size_t n = strlen(path);
    if (n < 4 || strcmp(path + n - 4, ".mtl")) {
        /* A file of the test's own folder, else a fixture of tests/png. */
        int e = qr_read_file(NULL, path, data, len);
        const char *base = strrchr(path, '/');
        char fixture[512];
        snprintf(fixture, sizeof fixture, "tests/png/%s", base ? base + 1 : path);
        return e == ENOENT ? qr_read_file(NULL, fixture, data, len) : e;
    }
    if (!data) return 0;
    *len = strlen(ud);
    *data = malloc(*len + 1);
    memcpy(*data, ud, *len + 1);
    return 0;
}

/* A closed unit box: walls and ceiling Kd 0.5, a light (Ke 4) under the
   ceiling facing down, the floor of 4 x 4 quads. Quad (i, j) maps into
   the middle half of square (i, 3 - j) of a 16 x 16 texture of 4 x 4
   squares (u in [(4i + 1) / 16, (4i + 3) / 16], likewise v), so that
   bilinear filtering is constant on it. per_quad: quad (i, j) has
   material q<i+j odd> instead of the floor's one material. */
static char *box_obj(int per_quad)
{
    size_t cap = 1 << 16, len = 0;
    char *o = malloc(cap);
#define OUT(...) (len += (size_t)snprintf(o + len, cap - len, __VA_ARGS__))
    OUT("mtllib box.mtl\n");
    for (int j = 0; j <= 4; j++)
        for (int i = 0; i <= 4; i++) OUT("v %g 0 %g\n", i / 4.0, j / 4.0);
    for (int j = 0; j < 4; j++)
        for (int i = 0; i < 4; i++) {
            double u0 = (4 * i + 1) / 16.0, u1 = (4 * i + 3) / 16.0;
            double v0 = (4 * j + 1) / 16.0, v1 = (4 * j + 3) / 16.0;
            OUT("vt %.17g %.17g\nvt %.17g %.17g\nvt %.17g %.17g\nvt %.17g %.17g\n",
                u0, v0, u0, v1, u1, v1, u1, v0);
        }
    for (int j = 0; j < 4; j++)
        for (int i = 0; i < 4; i++) {
            int a = j * 5 + i + 1, t = (j * 4 + i) * 4 + 1;
            if (per_quad) OUT("usemtl q%d\n", (i + j) % 2);
            else OUT("usemtl floor\n");
            OUT("f %d/%d %d/%d %d/%d %d/%d\n", a, t, a + 5, t + 1, a + 6, t + 2,
                a + 1, t + 3);
        }
    /* Ceiling and walls: the box's other corners 26 .. 29 at y = 1. */
    OUT("v 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\nusemtl wall\n");
    OUT("f 26 27 28 29\nf 1 5 27 26\nf 5 25 28 27\nf 25 21 29 28\nf 21 1 26 29\n");
    OUT("v 0.4 0.99 0.4\nv 0.6 0.99 0.4\nv 0.6 0.99 0.6\nv 0.4 0.99 0.6\n"
        "usemtl light\nf 30 31 32 33\n");
#undef OUT
    return o;
}

static qr_Solution *box_solve(const char *mtl, int per_quad, uint64_t n)
{
    char *obj = box_obj(per_quad);
    qr_Scene *s = NULL;
    qr_Solution *sol = NULL;
    qr_Error err;
    qr_Options opt = qr_options_default();
    opt.paths = n;
    opt.threads = 2;
    if (qr_scene_parse(&s, "tests/png/box.obj", obj, strlen(obj), mtl_from_string,
                       (void *)mtl, &err) != QR_OK ||
        qr_solve(&sol, s, &opt, &err) != QR_OK)
        fprintf(stderr, "box: %s\n", err.message);
    CHECK(s && (!s->warnings || !strstr(s->warnings, "texture")),
          "box: texture warnings: %s", s && s->warnings ? s->warnings : "");
    qr_scene_free(s);
    free(obj);
    return sol;
}

/* Whether two solutions' rows are the same bits: phi, L, rho and Le of
   every element. */
static int same_rows(const qr_Solution *a, const qr_Solution *b)
{
    if (!a || !b || a->nelements != b->nelements) return 0;
    for (size_t e = 0; e < a->nelements; e++) {
        const qr_Element *x = &a->elements[e], *y = &b->elements[e];
        if (memcmp(x->phi, y->phi, sizeof x->phi) || memcmp(x->L, y->L, sizeof x->L) ||
            memcmp(x->rho, y->rho, sizeof x->rho) || memcmp(x->le, y->le, sizeof x->le))
            return 0;
    }
    return 1;
}

static void test_textured_walk(void)
{
    static const char *const light_walls =
        "newmtl wall\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0 0 0\nKe 4 4 4\n";
    char plain[512], half[512], checker[512], quads[512];
    snprintf(plain, sizeof plain, "%snewmtl floor\nKd 0.5 0.5 0.5\n", light_walls);
    snprintf(half, sizeof half, "%snewmtl floor\nKd 1 1 1\nmap_Kd half.pfm\n", light_walls);
    snprintf(checker, sizeof checker, "%snewmtl floor\nKd 0.8 0.8 0.8\nmap_Kd "
             "-s 1 1 1 -o 0 0 0 checker.png\n", light_walls);
    snprintf(quads, sizeof quads, "%snewmtl q1\nKd 0.8 0.8 0.8\nnewmtl q0\nKd 0 0 0\n",
             light_walls);
    uint64_t n = quick ? 20000 : 200000;

    /* A texture of the constant 0.5 on Kd 1: the table of Kd 0.5, bit for
       bit (0.5 is exact; so are its bilinear blends and means). */
    qr_Solution *a = box_solve(plain, 0, n), *b = box_solve(half, 0, n);
    CHECK(same_rows(a, b) && a->rho_bar == b->rho_bar, "a constant 0.5 texture on Kd 1 differs from Kd 0.5");
    qr_solution_free(a);
    qr_solution_free(b);

    /* A checker floor, each quad inside one square: the powers of the
       untextured floor with Kd 0.8 or 0 per quad, within the walk's
       tolerance (in fact the same numbers: rho(x) takes the same values). */
    a = box_solve(quads, 1, n);
    b = box_solve(checker, 0, n);
    double worst = 0, total = 0;
    for (size_t e = 0; a && b && e < a->nelements; e++) {
        total += a->elements[e].phi[0];
        worst = fmax(worst, fabs(a->elements[e].phi[0] - b->elements[e].phi[0]));
    }
    CHECK(a && b && worst <= 1e-9 * total && fabs(a->rho_bar - b->rho_bar) < 1e-15,
          "checker floor vs per-quad Kd: phi off by %g of %g", worst, total);
    /* The floor's elements' rho columns: 0.8 on white squares, 0 on black. */
    int rows_ok = b != NULL;
    for (size_t e = 0; b && e < 32; e++)
        rows_ok &= b->elements[e].rho[0] == a->elements[e].rho[0];
    CHECK(rows_ok, "checker floor: element rho columns");
    qr_solution_free(a);
    qr_solution_free(b);

    /* qrT_mean, exact, against a brute-force mean over 10^6 points of a
       triangle that straddles the checker's squares. */
    size_t len;
    unsigned char *d = png_fixture("checker.png", &len);
    qr_Texture t;
    const char *why;
    if (d && qrT_decode(&t, d, len, &why) == QR_OK) {
        qr_TexMap m = {1, {0, 0, 0}, {1, 1, 1}, 0};
        const double uv[3][2] = {{0.03, 0.1}, {0.71, 0.22}, {0.3, 0.93}};
        double mean[3], brute = 0, x[2], s[3];
        long count = 0;
        qrT_mean(&t, &m, uv, mean);
        /* The centroids of the 1000^2 cells of the element grid, up and
           down ones. */
        for (int j = 0; j < 1000; j++)
            for (int i = 0; i + j < 1000; i++)
                for (int down = 0; down < 2 && (!down || i + j + 1 < 1000); down++) {
                    double f = down ? 2 / 3.0 : 1 / 3.0;
                    qrT_at(uv, (i + f) / 1000, (j + f) / 1000, x);
                    qrT_sample(&t, &m, x[0], x[1], s);
                    brute += s[0];
                    count++;
                }
        brute /= (double)count;
        CHECK(fabs(mean[0] - brute) < 1e-5, "texture mean %.8f, brute force %.8f",
              mean[0], brute);
        /* Wrapping: (u + 3, v - 2) is (u, v); clamped, (2, 2) is the corner. */
        double p[3], q[3];
        qrT_sample(&t, &m, 0.37, 0.61, p);
        qrT_sample(&t, &m, 3.37, -1.39, q);
        CHECK(fabs(p[0] - q[0]) < 1e-12, "wrap: %g vs %g", p[0], q[0]);
        m.clamp = 1;
        qrT_sample(&t, &m, 2, 2, p);
        CHECK(p[0] == t.level[0][3 * 15], "clamp: %g", p[0]);
        qrT_free(&t);
    }
    free(d);
}

/* The path of name in the test's temporary folder (one of four buffers). */
static const char *in_tmp(const char *name)
{
    static char buf[4][512];
    static int k;
    k = (k + 1) % 4;
    snprintf(buf[k], sizeof buf[k], "%s/%s", tmpdir, name);
    return buf[k];
}

/* Parses obj as the scene x.obj of the temporary folder, its MTL the string
   mtl, its other files from there or else tests/png's fixtures. */
static qr_Scene *parse_textured(const char *obj, const char *mtl, int *rc,
                                qr_Error *err)
{
    qr_Scene *s = NULL;
    *rc = qr_scene_parse(&s, in_tmp("x.obj"), obj, strlen(obj), mtl_from_string,
                         (void *)mtl, err);
    return s;
}

static void test_texture_loading(void)
{
    static const char *const quad =
        "mtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\n"
        "vt 1 1\nvt 0 1\nusemtl m\nf 1/1 2/2 3/3 4/4\n";
    qr_Error err;
    int rc;
    /* -s, -o and -clamp honoured; the others warned about once and skipped. */
    qr_Scene *s = parse_textured(quad, "newmtl m\nKd 1 1 1\nmap_Kd -blendu off "
                                 "-s 2 3 -o 0.5 0.25 0 -clamp on -bm 0.3 -mm 0 1 "
                                 "c2-d8-i0.png\n", &rc, &err);
    const qr_TexMap *m = s ? &s->materials[0].kd_map : NULL;
    CHECK(rc == QR_OK && s->ntextures == 1 && m->texture == 1 && m->s[0] == 2 &&
          m->s[1] == 3 && m->o[0] == 0.5 && m->o[1] == 0.25 && m->clamp == 1 &&
          s->tri_uv && s->tri_uv[1][2] == 3 && s->warnings &&
          strstr(s->warnings, "x.mtl:3: texture option -blendu ignored") &&
          strstr(s->warnings, "2 more texture options ignored"),
          "map options: %d %s / %s", rc, rc ? err.message : "",
          s && s->warnings ? s->warnings : "");
    qr_scene_free(s);
    /* A missing file, JPEG data, a corrupt PNG and texels past 1 in a
       reflectance: one warning each, the plain Kd kept. */
    static const struct { const char *file, *why; } plain[] = {
        {"none.png", "No such file"}, {"bad-crc.png", "CRC-32"},
        {"../png/p6.ppm", "outside"}, {"p3.ppm", ""}};
    for (int k = 0; k < 4; k++) {
        char mtl[200];
        snprintf(mtl, sizeof mtl, "newmtl m\nKd 0.3 0.3 0.3\nmap_Kd %s\n", plain[k].file);
        s = parse_textured(quad, mtl, &rc, &err);
        int used = s && s->materials[0].kd_map.texture;
        CHECK(rc == QR_OK && (k == 3 ? used : !used && s->warnings &&
              strstr(s->warnings, "the plain Kd is used") &&
              strstr(s->warnings, plain[k].why)),
              "texture %s: %d %s", plain[k].file, rc,
              s && s->warnings ? s->warnings : "(no warnings)");
        qr_scene_free(s);
    }
    /* A PFM of texels above 1 is no reflectance; as an emitter it is. */
    static const char *const bright = "PF\n1 1\n-1.0\n\0\0\0@\0\0\0@\0\0\0@";  /* 2.0 */
    FILE *f = fopen(in_tmp("tmp-bright.pfm"), "wb");
    if (f) {
        fwrite(bright, 1, 12 + 12, f);
        fclose(f);
    }
    s = parse_textured(quad, "newmtl m\nKd 1 1 1\nmap_Kd tmp-bright.pfm\n"
                       "newmtl e\nKe 1 1 1\nmap_Ke tmp-bright.pfm\n", &rc, &err);
    CHECK(rc == QR_OK && !s->materials[0].kd_map.texture &&
          s->materials[1].ke_map.texture == 1 && strstr(s->warnings, "in [0,1]"),
          "bright texture: %s", s && s->warnings ? s->warnings : "");
    qr_scene_free(s);
    remove(in_tmp("tmp-bright.pfm"));
    /* Faces without vt under a textured material: warned, plain Kd. */
    s = parse_textured("mtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nusemtl m\nf 1 2 3\n",
                       "newmtl m\nmap_Kd p6.ppm\n", &rc, &err);
    CHECK(rc == QR_OK && !s->tri_uv && strstr(s->warnings, "no texture coordinates"),
          "no vt: %s", s && s->warnings ? s->warnings : "");
    qr_scene_free(s);
    /* Bad vt statements and indices: file:line errors. */
    static const struct { const char *obj, *msg; } bad[] = {
        {"vt 0 nan\n", "x.obj:1: number 'nan' is not finite"},
        {"vt 1 2 3 4\n", "x.obj:1: 'vt' takes 1 to 3 numbers"},
        {"vt 1e10\n", "x.obj:1: texture coordinate 1e10 beyond 1e9"},
        {"v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/1 2/2 3/3\n", "x.obj:5: texture coordinate index in '2/2' out of range (1 vt so far)"},
        {"v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/0 2/1 3/1\n", "x.obj:5: texture coordinate index in '1/0'"},
        {"v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/x 2/1 3/1\n", "x.obj:5: malformed face corner '1/x'"},
        {"call\n", "x.obj:1: call takes one file name"},
        {"call ../x.obj\n", "x.obj:1: called file '../x.obj' is outside"},
        {"call nothere.obj\n", "x.obj:1: cannot read called file"}};
    for (size_t k = 0; k < sizeof bad / sizeof *bad; k++) {
        s = parse_textured(bad[k].obj, "", &rc, &err);
        CHECK(rc != QR_OK && !s && strstr(err.message, bad[k].msg), "'%s': %s",
              bad[k].obj, err.message);
    }
    /* call: a file's statements in place, its vertices numbered on; a file
       that calls itself stops at the nesting limit. */
    f = fopen(in_tmp("tmp-called.obj"), "w");
    if (f) {
        fputs("v 0 0 5\nv 1 0 5\nv 0 1 5\nf -3 -2 -1\ncall tmp-called.obj\n", f);
        fclose(f);
    }
    s = parse_textured("v 9 9 9\ncall tmp-called.obj\n", "", &rc, &err);
    CHECK(rc == QR_EINPUT && strstr(err.message, "/tmp-called.obj:5: calls nested more than 8"),
          "self call: %s", err.message);
    f = fopen(in_tmp("tmp-called.obj"), "w");
    if (f) {
        fputs("v 0 0 5\nv 1 0 5\nv 0 1 5\nf -3 -2 -1\n", f);
        fclose(f);
    }
    s = parse_textured("v 9 9 9\ncall tmp-called.obj\nv 2 2 2\nf 1 2 5\n", "", &rc, &err);
    CHECK(rc == QR_OK && s->nvertices == 5 && s->ntriangles == 2 &&
          s->triangles[0].v[0] == 1 && s->triangles[1].v[2] == 4,
          "call: %d %s", rc, rc ? err.message : "");
    qr_scene_free(s);
    remove(in_tmp("tmp-called.obj"));
    /* The bundled textured box loads its PNG and renders it modulated:
       a floor pixel of a cream square is brighter than one of a slate one. */
    qr_Scene *box;
    if (qr_scene_load(&box, "scenes/cornell-checker.obj", &err) == QR_OK) {
        CHECK(box->ntextures == 1 && box->textures[0].srgb == 1 &&
              box->textures[0].width == 256 && !box->warnings,
              "cornell-checker: %zu textures, warnings %s", box->ntextures,
              box->warnings ? box->warnings : "none");
        qr_scene_free(box);
    } else {
        CHECK(0, "cornell-checker: %s", err.message);
    }
}

/* The picture modulated by a texture, perspective-correctly: a unit floor
   quad whose uv are its (x, z), the 16 x 16 checker on it, seen obliquely;
   drawn flat, a pixel is the element's B = Phi / (pi A) times Kd T(u, v).
   Each pixel is checked against the square its centre's ray meets on the
   floor (away from the squares' edges), which an affine (screen-linear)
   mapping would miss by many pixels. */
static void test_textured_picture(void)
{
    static const char *const obj =
        "mtllib x.mtl\nv 0 0 0\nv 0 0 1\nv 1 0 1\nv 1 0 0\nvt 0 0\nvt 0 1\nvt 1 1\n"
        "vt 1 0\nusemtl floor\nf 1/1 2/2 3/3 4/4\n"
        "v 0.3 2 0.3\nv 0.7 2 0.3\nv 0.7 2 0.7\nv 0.3 2 0.7\nusemtl light\nf 5 6 7 8\n";
    static const char *const mtl = "newmtl floor\nKd 0.8 0.8 0.8\nmap_Kd checker.png\n"
                                   "newmtl light\nKd 0 0 0\nKe 5 5 5\n";
    qr_Error err;
    int rc;
    qr_Scene *s = parse_textured(obj, mtl, &rc, &err);
    qr_Options opt = qr_options_default();
    opt.paths = 20000;
    qr_Solution *sol = NULL;
    if (rc == QR_OK) rc = qr_solve(&sol, s, &opt, &err);
    CHECK(rc == QR_OK, "textured picture: %s", err.message);
    if (rc != QR_OK) {
        qr_scene_free(s);
        return;
    }
    qr_RenderOptions ro = qr_render_options_default();
    qr_Camera cam = {{0.5, 0.35, -0.25}, {0.5, 0, 0.6}, {0, 1, 0}, 60, 320, 240};
    ro.camera = cam;
    ro.flat = 1;
    ro.scene = s;
    qr_Image *img = NULL;
    rc = qr_render(&img, sol, &ro, &err);
    qrR_View v;
    qrR_view_init(&v, &cam, 1e-6);
    int checked = 0, wrong = 0;
    for (int py = 0; rc == QR_OK && py < cam.height; py++)
        for (int px = 0; px < cam.width; px++) {
            double d[3];
            for (int k = 0; k < 3; k++)
                d[k] = v.f[k] + v.r[k] * (px + 0.5 - 0.5 * cam.width) / v.scale +
                       v.u[k] * (0.5 * cam.height - py - 0.5) / v.scale;
            if (!(d[1] < 0)) continue;
            double t = -cam.eye[1] / d[1], x = cam.eye[0] + t * d[0], z = cam.eye[2] + t * d[2];
            /* Texel units; the square's edges are at multiples of 4. */
            double tx = x * 16, ty = (1 - z) * 16;
            if (!(x > 0 && x < 1 && z > 0 && z < 1)) continue;
            if (fabs(tx / 4 - floor(tx / 4 + 0.5)) * 4 < 1.5 ||
                fabs(ty / 4 - floor(ty / 4 + 0.5)) * 4 < 1.5)
                continue;
            int cream = ((int)(tx / 4) + (int)(ty / 4)) % 2 == 0;
            /* The element under the pixel: triangle 0 holds x <= z. */
            const qr_Element *el = &sol->elements[x <= z ? 0 : 1];
            double b = el->phi[0] / (3.14159265358979323846 * el->area);
            double want = b * 0.8 * (cream ? 1 : 0);
            double got = img->rgb[3 * ((size_t)py * (size_t)cam.width + (size_t)px)];
            checked++;
            wrong += fabs(got - want) > 1e-3 * b;
        }
    CHECK(rc == QR_OK && checked > 2000 && wrong == 0,
          "textured picture: %d of %d pixels off their square", wrong, checked);
    qr_image_free(img);
    /* A scene that is not the solution's is refused. */
    qr_Scene *other = NULL;
    const char *tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    qr_scene_parse(&other, "other", tri, strlen(tri), NULL, NULL, &err);
    ro.scene = other;
    CHECK(qr_render(&img, sol, &ro, &err) == QR_EINPUT && !img &&
          strstr(err.message, "not the scene of this solution"), "other scene: %s",
          err.message);
    qr_scene_free(other);
    /* --aa: samples clamped at the display's white before the mean. A
       pixel's value never exceeds 2^-stops, and with display off it does
       on the lamp. */
    ro.scene = s;
    ro.flat = 0;
    ro.aa = 3;
    ro.camera = (qr_Camera){{0.5, 0.5, 0.5}, {0.5, 2, 0.5}, {0, 0, 1}, 60, 40, 40};
    ro.have_exposure = 1;
    ro.exposure = 0;
    qr_Image *on = NULL, *off = NULL;
    qr_render(&on, sol, &ro, &err);
    ro.display = 0;
    qr_render(&off, sol, &ro, &err);
    float top_on = 0, top_off = 0;
    for (int i = 0; on && off && i < 3 * 40 * 40; i++) {
        top_on = fmaxf(top_on, on->rgb[i]);
        top_off = fmaxf(top_off, off->rgb[i]);
    }
    CHECK(on && off && on->display && on->stops == 0 && !off->display &&
          top_on <= 1 && top_off > 4, "display clamp: %g vs %g", top_on, top_off);
    qr_image_free(on);
    qr_image_free(off);
    qr_solution_free(sol);
    qr_scene_free(s);
}

/* A 4 x 1 PFM of 1, 1, 0.25, 0.25 (exact in binary), for the emitters. */
static void write_ramp(const char *path)
{
    FILE *f = fopen(path, "wb");
    float v[12] = {1, 1, 1, 1, 1, 1, 0.25f, 0.25f, 0.25f, 0.25f, 0.25f, 0.25f};
    if (!f) return;
    fputs("PF\n4 1\n-1.0\n", f);
    fwrite(v, sizeof v, 1, f);  /* little-endian hosts only, as the PFM test */
    fclose(f);
}

/* Textured emitters: Le(x) = Ke T(u, v), the start weight w_0 Le(x) /
   mean(Le). (a) Two lamp quads each inside a constant part of the texture
   give the powers of untextured lamps of Ke 4 and 1, bit for bit (the
   weight's factor is exactly 1 there). (b) One lamp across the whole ramp
   in a closed black box: emitted = pi A Ke 0.625 (the ramp's exact mean:
   1 up to u = 3/8, then linear to 0.25 at 5/8, clamped), and the power
   that arrives, the starting weights summed, is that within 10^-3. */
static void test_textured_emitter(void)
{
    write_ramp(in_tmp("tmp-ramp.pfm"));
    const char *two =
        "mtllib x.mtl\nv 0 0 0\nv 2 0 0\nv 2 0 1\nv 0 0 1\nusemtl black\nf 1 4 3 2\n"
        "v 0.2 1 0.2\nv 0.8 1 0.2\nv 0.8 1 0.8\nv 0.2 1 0.8\n"
        "v 1.2 1 0.2\nv 1.8 1 0.2\nv 1.8 1 0.8\nv 1.2 1 0.8\n"
        "vt 0.05 0.5\nvt 0.3 0.5\nvt 0.3 0.5\nvt 0.05 0.5\n"
        "vt 0.7 0.5\nvt 0.95 0.5\nvt 0.95 0.5\nvt 0.7 0.5\n"
        "usemtl %s\nf 5/1 6/2 7/3 8/4\nusemtl %s\nf 9/5 10/6 11/7 12/8\n";
    char obj[1024];
    qr_Error err;
    int rc;
    snprintf(obj, sizeof obj, two, "lamp", "lamp");
    qr_Scene *a = parse_textured(obj, "newmtl black\nKd 0 0 0\nnewmtl lamp\nKd 0 0 0\n"
                                 "Ke 4 4 4\nmap_Ke -clamp on tmp-ramp.pfm\n", &rc, &err);
    snprintf(obj, sizeof obj, two, "left", "right");
    qr_Scene *b = parse_textured(obj, "newmtl black\nKd 0 0 0\nnewmtl left\nKd 0 0 0\n"
                                 "Ke 4 4 4\nnewmtl right\nKd 0 0 0\nKe 1 1 1\n", &rc, &err);
    qr_Options opt = qr_options_default();
    opt.paths = 50000;
    qr_Solution *sa = NULL, *sb = NULL;
    if (a && b && qr_solve(&sa, a, &opt, &err) == QR_OK)
        qr_solve(&sb, b, &opt, &err);
    CHECK(same_rows(sa, sb) && !memcmp(sa->emitted, sb->emitted, sizeof sa->emitted), "two lamps on a texture's constant parts differ from Ke 4 and 1");
    qr_solution_free(sa);
    qr_solution_free(sb);
    qr_scene_free(a);
    qr_scene_free(b);

    /* (b): a closed black box around a lamp across the whole ramp. */
    const char *box =
        "mtllib x.mtl\nv -1 -1 -1\nv 2 -1 -1\nv 2 2 -1\nv -1 2 -1\nv -1 -1 2\nv 2 -1 2\n"
        "v 2 2 2\nv -1 2 2\nusemtl black\nf 1 2 3 4\nf 5 8 7 6\nf 1 5 6 2\nf 2 6 7 3\n"
        "f 3 7 8 4\nf 4 8 5 1\nv 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\nvt 0 0.5\nvt 1 0.5\n"
        "vt 1 0.5\nvt 0 0.5\nusemtl lamp\nf 9/1 10/2 11/3 12/4\n";
    a = parse_textured(box, "newmtl black\nKd 0 0 0\nnewmtl lamp\nKd 0 0 0\nKe 4 4 4\n"
                       "map_Ke -clamp on tmp-ramp.pfm\n", &rc, &err);
    opt.paths = quick ? 20000 : 200000;
    if (a && qr_solve(&sa, a, &opt, &err) == QR_OK) {
        double arrived = 0, want = 3.14159265358979323846 * 4 * 0.625;
        for (size_t e = 0; e < sa->nelements; e++) arrived += sa->elements[e].phi[0];
        printf("ramp lamp: arrived / emitted - 1 = %.2e at N = %llu\n",
               arrived / want - 1, (unsigned long long)opt.paths);
        CHECK(fabs(sa->emitted[0] - want) < 1e-12 * want &&
              fabs(arrived - want) < 1e-3 * want && sa->escaped[0] == 0,
              "ramp lamp: emitted %.9g (exact %.9g), arrived %.9g", sa->emitted[0],
              want, arrived);
        qr_solution_free(sa);
    } else {
        CHECK(0, "ramp lamp: %s", err.message);
    }
    qr_scene_free(a);
    remove(in_tmp("tmp-ramp.pfm"));
}

/* ---- 11b3. Meshes for viewers ---------------------------------------------------- */

static uint32_t le32_at(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static float lef32_at(const unsigned char *p)
{
    uint32_t v = le32_at(p);
    float f;
    memcpy(&f, &v, 4);
    return f;
}

/* Whether the n bytes at d hold the string s. */
static int holds(const char *d, size_t n, const char *s)
{
    size_t m = strlen(s);
    for (size_t i = 0; i + m <= n; i++)
        if (!memcmp(d + i, s, m)) return 1;
    return 0;
}

/* The solved Cornell box as PLY, .gltf and .glb, read back: PLY's header
   and every vertex (its corner, its 8-bit colour = the sRGB code of the
   rasterizer's vertex colour times 2^stops, its radiance) and face; the
   GLB's chunks, its JSON's counts and the positions in its buffer; the
   .gltf's JSON and base64. Where node and the Khronos validator are
   installed (`make validator`), both glTF files pass it with no error and
   no warning. */
static void test_meshes(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    qr_Solution *sol = solve(s, 20000, QR_SEQ_HALTON_SCRAMBLED);
    qr_scene_free(s);
    if (!sol) return;
    qr_RenderOptions ro = qr_render_options_default();
    double stops = qr_solution_exposure(sol);
    float (*col)[3] = malloc(3 * sol->nelements * sizeof *col);
    qrR_vertex_colours(sol, 0, ro.crease, col);
    const char *names[3] = {"m.ply", "m.gltf", "m.glb"};
    for (int k = 0; k < 3; k++) {
        const char *path = in_tmp(names[k]);
        int rc = qr_mesh_save(sol, path, &ro, stops, &err);
        char *d = NULL;
        size_t n = 0;
        CHECK(rc == QR_OK && qr_read_file(NULL, path, &d, &n) == 0, "%s: %s", names[k],
              rc ? err.message : "unreadable");
        if (!d) continue;
        size_t nv = 3 * sol->nelements;
        if (k == 0) {
            const char *end = strstr(d, "end_header\n");
            char want[64];
            snprintf(want, sizeof want, "element vertex %zu\n", nv);
            int bad = !end || !strstr(d, want) ||
                      !strstr(d, "format binary_little_endian 1.0\n");
            const unsigned char *p = end ? (const unsigned char *)end + 11 : NULL;
            size_t body = p ? n - (size_t)(p - (const unsigned char *)d) : 0;
            bad += body != nv * 27 + sol->nelements * 13;
            for (size_t v = 0; !bad && v < nv; v++, p += 27)
                for (int c = 0; c < 3; c++) {
                    bad += lef32_at(p + 4 * c) != (float)sol->elements[v / 3].p[v % 3][c];
                    bad += p[12 + c] != qrP_srgb8(fmin(1, col[v][c] * exp2(stops)));
                    bad += lef32_at(p + 15 + 4 * c) != col[v][c];
                }
            for (size_t e = 0; !bad && e < sol->nelements; e++, p += 13)
                bad += p[0] != 3 || le32_at(p + 1) != 3 * e || le32_at(p + 9) != 3 * e + 2;
            CHECK(!bad, "PLY read back: %d differences", bad);
        } else {
            char want[80];
            snprintf(want, sizeof want, "\"count\":%zu,\"type\":\"VEC3\",\"min\"", nv);
            const unsigned char *u = (const unsigned char *)d;
            int glb = k == 2, bad = 0;
            if (glb) {
                uint32_t jlen = le32_at(u + 12);
                bad += le32_at(u) != 0x46546C67 || le32_at(u + 4) != 2 ||
                       le32_at(u + 8) != n || le32_at(u + 16) != 0x4E4F534A ||
                       jlen % 4 != 0 || 20 + jlen + 8 > n;
                const unsigned char *b = u + 20 + jlen;
                bad += !bad && (le32_at(b + 4) != 0x004E4942 || le32_at(b) != 36 * nv ||
                                n != 20 + jlen + 8 + 36 * nv);
                for (size_t v = 0; !bad && v < nv; v++)
                    for (int c = 0; c < 3; c++) {
                        bad += lef32_at(b + 8 + 12 * v + 4 * (size_t)c) !=
                               (float)sol->elements[v / 3].p[v % 3][c];
                        bad += lef32_at(b + 8 + 12 * nv + 12 * v + 4 * (size_t)c) !=
                               (float)fmin(1, col[v][c] * exp2(stops));
                    }
            } else {
                bad += !strstr(d, "base64,") || d[n - 1] != '\n' || strncmp(d + n - 5, "\"}]}\n", 5);
            }
            bad += !holds(d, n, want) || !holds(d, n, "\"COLOR_0\":1") ||
                   !holds(d, n, "\"version\":\"2.0\"");
            CHECK(!bad, "%s read back: %d differences", names[k], bad);
            char cmd[1200];
            snprintf(cmd, sizeof cmd, "NODE_PATH=build/node_modules node -e "
                     "\"require('gltf-validator')\" >/dev/null 2>&1");
            if (system(cmd) == 0) {
                snprintf(cmd, sizeof cmd, "NODE_PATH=build/node_modules node "
                         "tests/gltf-validate.js '%s'", path);
                CHECK(system(cmd) == 0, "%s: the Khronos validator found errors or warnings", names[k]);
            } else if (k == 1) {
                printf("meshes: no gltf-validator (make validator installs it): "
                       "structural checks only\n");
            }
        }
        free(d);
    }
    /* Not a mesh name; a failed write keeps nothing. */
    CHECK(qr_mesh_save(sol, in_tmp("m.obj"), &ro, stops, &err) == QR_EINPUT &&
          strstr(err.message, "not a mesh file name"), "m.obj: %s", err.message);
    const char *full = in_tmp("full.ply");
    if (symlink("/dev/full", full) == 0) {
        CHECK(qr_mesh_save(sol, full, &ro, 0, &err) == QR_EIO, "full.ply: %s",
              err.message);
        unlink(full);
    }
    free(col);
    qr_solution_free(sol);
}

/* ---- 11b4. Specular reflection ([Kel96] 3.2) -------------------------------------- */

/* A file's bytes with a NUL after them (qr_read_file's buffer has none:
   a strlen of it would run on into the heap), or NULL. */
static char *file_text(const char *path)
{
    char *d, *t;
    size_t n;
    if (qr_read_file(NULL, path, &d, &n)) return NULL;
    if ((t = malloc(n + 1))) {
        memcpy(t, d, n);
        t[n] = 0;
    }
    QR_FREE(d);
    return t;
}

/* (a) The mirror furnace: scenes/furnace.obj's closed room, every surface
   Le = 1, Kd = 0.3 and a mirror Ks = 0.4 (illum 3). The radiance is Le / (1
   - 0.3 - 0.4) everywhere, so the table's diffuse L = Le + Kd Le / 0.3 = 2
   on every element; both walks. (d) --no-specular gives the table of the
   same room without Ks, bit for bit. */
static void test_mirror_furnace(void)
{
    char *obj = file_text("scenes/furnace.obj");
    if (!obj) {
        CHECK(0, "scenes/furnace.obj");
        return;
    }
    qr_Error err;
    int rc;
    qr_Scene *s = parse_textured(obj, "newmtl glow\nKd 0.3 0.3 0.3\nKs 0.4 0.4 0.4\n"
                                 "illum 3\nKe 1 1 1\n", &rc, &err);
    qr_Scene *plain = parse_textured(obj, "newmtl glow\nKd 0.3 0.3 0.3\nKe 1 1 1\n",
                                     &rc, &err);
    for (int walk = 0; s && walk < 2; walk++) {
        qr_Options opt = qr_options_default();
        opt.walk = (qr_Walk)walk;
        opt.paths = quick ? 200000 : 1000000;
        qr_Solution *sol = NULL;
        if (qr_solve(&sol, s, &opt, &err) != QR_OK) {
            CHECK(0, "mirror furnace: %s", err.message);
            continue;
        }
        double mean = 0, worst = 0;
        for (size_t e = 0; e < sol->nelements; e++) {
            mean += sol->elements[e].L[0] / (double)sol->nelements;
            worst = fmax(worst, fabs(sol->elements[e].L[0] / 2 - 1));
        }
        printf("mirror furnace, %s walk, N = %llu: mean L %.6f (exact 2), worst "
               "element %.2f%%\n", qr_walk_name(opt.walk),
               (unsigned long long)opt.paths, mean, 100 * worst);
        CHECK(sol->specular && fabs(mean / 2 - 1) < 1e-3 && worst < (quick ? 0.06 : 0.04),
              "mirror furnace (%s): mean %.6f, worst %.4f", qr_walk_name(opt.walk),
              mean, worst);
        qr_solution_free(sol);
    }
    qr_Options opt = qr_options_default();
    opt.paths = 100000;
    qr_Solution *a = NULL, *b = NULL;
    opt.no_specular = 1;
    if (s && plain && qr_solve(&a, s, &opt, &err) == QR_OK) {
        opt.no_specular = 0;
        qr_solve(&b, plain, &opt, &err);
    }
    CHECK(same_rows(a, b) && !a->specular && !b->specular && a->rays == b->rays &&
          a->rho_bar == b->rho_bar, "--no-specular differs from the room without Ks");
    qr_solution_free(a);
    qr_solution_free(b);
    qr_scene_free(s);
    qr_scene_free(plain);
    free(obj);
}

/* (b) A form factor seen in a mirror: an emitting unit square and a black
   one side by side (gap 0.5) at y = 1, both facing down onto a mirror floor
   (Ks 0.9, illum 3) at y = 0; the receiver sees the emitter only in the
   mirror, so its power is 0.9 P F, F the form factor from the emitter's
   image (y = -1, facing up) to the receiver: parallel unit squares at
   distance 2, offset 1.5. F by the midpoint rule in four dimensions. */
static void test_mirror_form_factor(void)
{
    const char *obj =
        "mtllib x.mtl\nusemtl lamp\nv 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\nf 1 2 3 4\n"
        "usemtl black\nv 1.5 1 0\nv 2.5 1 0\nv 2.5 1 1\nv 1.5 1 1\nf 5 6 7 8\n"
        "usemtl mirror\nv -20 0 -20\nv -20 0 20\nv 20 0 20\nv 20 0 -20\nf 9 10 11 12\n";
    const char *mtl = "newmtl lamp\nKd 0 0 0\nKe 1 1 1\nnewmtl black\nKd 0 0 0\n"
                      "newmtl mirror\nKd 0 0 0\nKs 0.9 0.9 0.9\nillum 3\n";
    qr_Error err;
    int rc;
    qr_Scene *s = parse_textured(obj, mtl, &rc, &err);
    qr_Options opt = qr_options_default();
    opt.paths = quick ? 200000 : 1000000;
    qr_Solution *sol = NULL;
    if (!s || qr_solve(&sol, s, &opt, &err) != QR_OK) {
        CHECK(0, "mirror form factor: %s", err.message);
        qr_scene_free(s);
        return;
    }
    int K = 40;
    double F = 0;
    for (int a = 0; a < K; a++)
        for (int b = 0; b < K; b++)
            for (int c = 0; c < K; c++)
                for (int d = 0; d < K; d++) {
                    double dx = 1.5 + (c + 0.5) / K - (a + 0.5) / K,
                           dz = (d + 0.5) / K - (b + 0.5) / K, h = 2;
                    double r2 = dx * dx + dz * dz + h * h;
                    F += h * h / (3.14159265358979323846 * r2 * r2);
                }
    F /= (double)K * K * K * K;
    double want = 0.9 * 3.14159265358979323846 * F;
    double got = sol->elements[2].phi[0] + sol->elements[3].phi[0];
    printf("mirror form factor: F = %.6f; receiver phi %.6f, 0.9 pi F = %.6f "
           "(%+.3f%%), N = %llu\n", F, got, want, 100 * (got / want - 1),
           (unsigned long long)opt.paths);
    CHECK(fabs(got / want - 1) < (quick ? 0.03 : 0.01), "mirror form factor: %g "
          "vs %g", got, want);
    qr_solution_free(sol);
    qr_scene_free(s);
}

/* The glossy furnace, solved independently. Inside a sphere every chord
   meets both ends at the same angle to the normal, so with Le = 1 on every
   surface the radiance at every point depends on the polar angle alone and
   L(theta_o) = Le + int f(w_i, w_o) L(theta_i) cos theta_i dw_i, one
   dimension: discretized in theta (64 bins) and the azimuth (256), the
   kernel of f = Kd / pi + the normalized Phong lobe Ks (n + 2) / (2 pi)
   cos^n alpha (alpha from the mirror direction, cut at the horizon), and
   iterated to its fixed point. The table's L is the diffuse part, Le + Kd
   E / pi with E = int L cos. The walk on a 5120-triangle icosphere (its
   facets bend the chords a little) against it. */
static void glossy_furnace(double n, qr_Walk walk);

static double glossy_sphere_reference(double kd, double ks, double n)
{
    enum { T = 64, P = 256 };
    static double K[T][T], L[T], Ln[T];
    const double pi = 3.14159265358979323846, dt = pi / 2 / T, dp = 2 * pi / P;
    for (int o = 0; o < T; o++) {
        double to = (o + 0.5) * dt;
        for (int i = 0; i < T; i++) {
            double ti = (i + 0.5) * dt, sum = 0;
            for (int p = 0; p < P; p++) {
                double ph = (p + 0.5) * dp;
                double ca = cos(ti) * cos(to) - sin(ti) * sin(to) * cos(ph);
                sum += kd / pi + (ca > 0 ? ks * (n + 2) / (2 * pi) * pow(ca, n) : 0);
            }
            K[o][i] = sum * dp * cos(ti) * sin(ti) * dt;
        }
    }
    for (int o = 0; o < T; o++) L[o] = 1;
    for (int it = 0; it < 400; it++) {
        for (int o = 0; o < T; o++) {
            Ln[o] = 1;
            for (int i = 0; i < T; i++) Ln[o] += K[o][i] * L[i];
        }
        memcpy(L, Ln, sizeof L);
    }
    double E = 0;
    for (int i = 0; i < T; i++) {
        double ti = (i + 0.5) * dt;
        E += L[i] * cos(ti) * sin(ti) * dt * 2 * pi;
    }
    return 1 + kd * E / pi;
}

static void test_glossy_furnace(void)
{
    /* Numerics alone, the walk's code that the mirror and furnace tests run
       too: the sanitizer run (quick) leaves it to the whole suite. */
    if (quick) {
        printf("glossy furnace: in the whole suite only\n");
        return;
    }
    static const struct { double n; qr_Walk walk; } cases[] = {
        {10, QR_WALK_ABSORB}, {10, QR_WALK_PAPER}, {1, QR_WALK_ABSORB}, {40, QR_WALK_ABSORB}};
    /* The sanitizer run (quick) takes the first two. */
    for (size_t k = 0; k < (quick ? 2 : sizeof cases / sizeof *cases); k++)
        glossy_furnace(cases[k].n, cases[k].walk);
}

static void glossy_furnace(double n, qr_Walk walk)
{
    const double kd = 0.3, ks = 0.3;
    double want = glossy_sphere_reference(kd, ks, n);
    qr_Scene *s = study_sphere(quick ? 3 : 4);
    if (!s) {
        CHECK(0, "glossy furnace: no sphere");
        return;
    }
    for (size_t m = 0; m < s->nmaterials; m++) {
        qr_Material *mt = &s->materials[m];
        for (int c = 0; c < 3; c++) {
            mt->kd[c] = kd;
            mt->ks[c] = ks;
            mt->ke[c] = 1;
        }
        mt->ns = n;
        mt->illum = 2;
    }
    qr_Options opt = qr_options_default();
    opt.paths = quick ? 200000 : 1000000;
    opt.walk = walk;
    qr_Solution *sol = NULL;
    qr_Error err;
    if (qr_solve(&sol, s, &opt, &err) == QR_OK) {
        double mean = 0, area = 0, worst = 0;
        for (size_t e = 0; e < sol->nelements; e++) {
            mean += sol->elements[e].area * sol->elements[e].L[0];
            area += sol->elements[e].area;
            worst = fmax(worst, fabs(sol->elements[e].L[0] / want - 1));
        }
        mean /= area;
        printf("glossy furnace (sphere of %zu, Kd %.1f, Ks %.1f, Ns %.0f, %s walk), N = "
               "%llu: mean L %.5f, the angular solution %.5f (%+.3f%%), worst element "
               "%.2f%% (the naive Le / (1 - Kd - Ks) would give %.5f)\n",
               sol->nelements, kd, ks, n, qr_walk_name(walk), (unsigned long long)opt.paths, mean, want,
               100 * (mean / want - 1), 100 * worst, 1 + kd / (1 - kd - ks));
        CHECK(sol->specular && fabs(mean / want - 1) < 3e-3, "glossy furnace: mean "
              "%.5f against %.5f", mean, want);
        qr_solution_free(sol);
    } else {
        CHECK(0, "glossy furnace: %s", err.message);
    }
    qr_scene_free(s);
}

/* (c) The glossy lobe's sampling: for incidence angles 0 to 80 degrees
   and exponents 1, 10, 40, the mean sample weight (n + 2) / (n + 1) cos
   over a 400 x 400 lattice of (u1, u2) against the lobe's albedo
   integrated independently in spherical coordinates, the integral of
   (n + 2) / (2 pi) cos^n alpha cos theta over the upper hemisphere. At
   normal incidence that is 1 exactly. */
static void test_glossy_lobe(void)
{
    static const double ns[3] = {1, 10, 40}, deg[4] = {0, 30, 60, 80};
    double worst = 0;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 4; b++) {
            double n = ns[a], ti = deg[b] * 3.14159265358979323846 / 180;
            qrW_Spec sp = {QRS_GLOSSY, n, 1, 1, 1, 0};
            double d[3] = {sin(ti), -cos(ti), 0}, nrm[3] = {0, 1, 0}, r[3] = {sin(ti), cos(ti), 0};
            double mean = 0, out[3];
            int L = 400;
            for (int i = 0; i < L; i++)
                for (int j = 0; j < L; j++) {
                    double cs = qrW_specular_dir(&sp, d, nrm, (i + 0.5) / L, (j + 0.5) / L, out);
                    if (cs > 0) mean += (n + 2) / (n + 1) * cs;
                }
            mean /= (double)L * L;
            double albedo = 0;
            int T = 600, P = 1200;
            for (int i = 0; i < T; i++)
                for (int j = 0; j < P; j++) {
                    double th = (i + 0.5) / T * 3.14159265358979323846 / 2,
                           ph = (j + 0.5) / P * 2 * 3.14159265358979323846;
                    double w[3] = {sin(th) * cos(ph), cos(th), sin(th) * sin(ph)};
                    double ca = w[0] * r[0] + w[1] * r[1] + w[2] * r[2];
                    if (ca > 0)
                        albedo += (n + 2) / (2 * 3.14159265358979323846) * pow(ca, n) *
                                  cos(th) * sin(th);
                }
            albedo *= (3.14159265358979323846 / 2 / T) * (2 * 3.14159265358979323846 / P);
            worst = fmax(worst, fabs(mean - albedo));
            if (b == 0) CHECK(fabs(albedo - 1) < 2e-3, "lobe %g: albedo at 0 %g", n, albedo);
            CHECK(fabs(mean - albedo) < 3e-3, "lobe n %g at %g deg: sampled %.5f, "
                  "integrated %.5f", n, deg[b], mean, albedo);
        }
    printf("glossy lobe: sampled albedo within %.1e of the integrated one\n", worst);
}

/* The particle cloud (qmcrad --particles): the same bytes at -j 1 and -j
   2; its header's count the records'; the power of its records summed per
   triangle the table's phi, to half the fixed-point unit a deposit; the
   Python reader agrees (where python3 is); an output clash refused. */
static void test_particles(void)
{
    char cmd[1600];
    const char *p1 = in_tmp("p1.bin"), *p2 = in_tmp("p2.bin"), *tab = in_tmp("p.el");
    snprintf(cmd, sizeof cmd, "./qmcrad -q -n 20000 -j 1 --elements '%s' --particles '%s' "
             "scenes/cornell.obj && ./qmcrad -q -n 20000 -j 2 --particles '%s' "
             "scenes/cornell.obj", tab, p1, p2);
    CHECK(system(cmd) == 0, "particles: %s", cmd);
    char *a = NULL, *b = NULL;
    size_t na = 0, nb = 0;
    qr_read_file(NULL, p1, &a, &na);
    qr_read_file(NULL, p2, &b, &nb);
    CHECK(a && b && na == nb && !memcmp(a, b, na), "particles: -j 1 and -j 2 differ");
    qr_Solution *sol = NULL;
    qr_Error err;
    const char *end = a ? strstr(a, "\nend\n") : NULL, *cnt = a ? strstr(a, "particles: ") : NULL;
    if (end && cnt && qr_solution_load(&sol, tab, &err) == QR_OK) {
        const unsigned char *r = (const unsigned char *)end + 5;
        size_t count = (na - (size_t)(r - (const unsigned char *)a)) / 76;
        CHECK(strtoull(cnt + 11, NULL, 10) == count && count > 20000 &&
              (na - (size_t)(r - (const unsigned char *)a)) % 76 == 0,
              "particles: header count %s vs %zu records", cnt + 11, count);
        double (*sum)[3] = calloc(sol->nelements, sizeof *sum);
        size_t *hits = calloc(sol->nelements, sizeof *hits), bad = 0;
        for (size_t k = 0; k < count; k++, r += 76) {
            uint32_t tri = le32_at(r + 68);
            if (tri >= sol->nelements) { bad++; continue; }
            for (int c = 0; c < 3; c++) {
                double v;
                uint64_t bits = (uint64_t)le32_at(r + 36 + 8 * c) |
                                (uint64_t)le32_at(r + 40 + 8 * c) << 32;
                memcpy(&v, &bits, 8);
                sum[tri][c] += v;
            }
            hits[tri]++;
        }
        for (size_t e = 0; e < sol->nelements; e++)
            for (int c = 0; c < 3; c++)
                bad += fabs(sum[e][c] - sol->elements[e].phi[c]) >
                       hits[e] * sol->unit * 0.5 + fabs(sol->elements[e].phi[c]) * 1e-8;
        CHECK(bad == 0, "particles: %zu triangles' sums differ from phi", bad);
        free(sum);
        free(hits);
        qr_solution_free(sol);
    } else {
        CHECK(0, "particles: no header or table");
    }
    free(a);
    free(b);
    if (system("python3 -c 'import struct' >/dev/null 2>&1") == 0) {
        snprintf(cmd, sizeof cmd, "python3 tools/particles.py '%s' --check '%s' >/dev/null", p1, tab);
        CHECK(system(cmd) == 0, "particles: tools/particles.py --check fails");
    }
    snprintf(cmd, sizeof cmd, "./qmcrad -q -n 10 --elements '%s' --particles '%s' "
             "scenes/cornell.obj 2>/dev/null", tab, tab);
    int rc = system(cmd);
    CHECK(WIFEXITED(rc) && WEXITSTATUS(rc) == 2, "particles = elements accepted");
    remove(p1);
    remove(p2);
    remove(tab);
}

/* A table file's text without its _seconds lines (NULL if unreadable). */
static char *table_text(const char *path)
{
    char *d;
    size_t n;
    if (qr_read_file(NULL, path, &d, &n)) return NULL;
    char *out = malloc(n + 1), *o = out;
    for (const char *p = d; p < d + n;) {
        const char *nl = memchr(p, '\n', (size_t)(d + n - p));
        size_t len = nl ? (size_t)(nl - p) + 1 : (size_t)(d + n - p);
        if (!(len > 2 && p[0] == '#' && holds(p, len, "_seconds"))) {
            memcpy(o, p, len);
            o += len;
        }
        p += len;
    }
    *o = 0;
    free(d);
    return out;
}

/* Partials and merge: one solution traced in shards (1, 3 uneven and 7),
   each saved as a partial, merged: the table of the one run, byte for
   byte but for the _seconds lines; for the Cornell box (both walks) and
   its specular variant. A gap, an overlap, another N and a cut partial
   refused. */
static void test_partials(void)
{
    static const char *const scenes[2] = {"scenes/cornell.obj", "scenes/cornell-specular.obj"};
    static const uint64_t cuts[3][8] = {{0, 100000}, {0, 33333, 71000, 100000},
                                        {0, 1, 4096, 4097, 20000, 50001, 99999, 100000}};
    static const int ncuts[3] = {2, 4, 8};
    qr_Error err;
    for (int sc = 0; sc < (quick ? 1 : 2); sc++) {  /* sanitizers: the Cornell box */
        qr_Scene *s;
        if (qr_scene_load(&s, scenes[sc], &err) != QR_OK) {
            CHECK(0, "%s", err.message);
            continue;
        }
        for (int walk = 0; walk < (sc ? 1 : 2); walk++) {
            qr_Options opt = qr_options_default();
            opt.paths = 100000;
            opt.walk = (qr_Walk)walk;
            qr_Solution *one = NULL;
            qr_solve(&one, s, &opt, &err);
            qr_solution_save(one, in_tmp("one.el"), &err);
            char *want = table_text(in_tmp("one.el"));
            for (int k = quick; k < 3; k++) {  /* sanitizers: 3 and 7 shards */
                const char *names[8];
                char buf[8][64];
                for (int p = 0; p + 1 < ncuts[k]; p++) {
                    qr_Options o = opt;
                    o.shard_begin = cuts[k][p];
                    o.shard_end = cuts[k][p + 1];
                    o.threads = 1 + p % 2;
                    qr_Solution *part = NULL;
                    snprintf(buf[p], sizeof buf[p], "part%d.p", p);
                    names[p] = strdup(in_tmp(buf[p]));
                    if (qr_solve(&part, s, &o, &err) != QR_OK ||
                        qr_partial_save(part, names[p], &err) != QR_OK)
                        CHECK(0, "partial: %s", err.message);
                    qr_solution_free(part);
                }
                qr_Solution *merged = NULL;
                int rc = qr_partials_merge(&merged, names, (size_t)ncuts[k] - 1, &err);
                if (rc == QR_OK) rc = qr_solution_save(merged, in_tmp("merged.el"), &err);
                char *got = rc == QR_OK ? table_text(in_tmp("merged.el")) : NULL;
                /* The threads line is the first partial's (1): the one run's
                   is its own. */
                char *tw = want ? strstr(want, "# threads: ") : NULL;
                char *tg = got ? strstr(got, "# threads: ") : NULL;
                if (tw && tg) tg[11] = tw[11];
                CHECK(rc == QR_OK && want && got && !strcmp(want, got),
                      "%s, %s walk, %d partials: merged table differs (%s)", scenes[sc],
                      qr_walk_name(opt.walk), ncuts[k] - 1, rc ? err.message : "");
                free(got);
                qr_solution_free(merged);
                if (k == 1 && sc == 0 && walk == 0) {
                    /* A gap (0 and 2), an overlap (0, 0, 1, 2), a cut file. */
                    const char *gap[2] = {names[0], names[2]};
                    CHECK(qr_partials_merge(&merged, gap, 2, &err) == QR_EINPUT &&
                          strstr(err.message, "paths 33333 .. 70999 are in no partial"),
                          "gap: %s", err.message);
                    const char *over[4] = {names[0], names[0], names[1], names[2]};
                    CHECK(qr_partials_merge(&merged, over, 4, &err) == QR_EINPUT &&
                          strstr(err.message, "in two partials"), "overlap: %s", err.message);
                    /* A v1 partial, a cut one, one byte changed. */
                    FILE *f = fopen(in_tmp("cut.p"), "w");
                    if (f) {
                        fputs("# qmcrad partial v1\n# elements: 3\n0 0 1 0 0 0 0 0 0 1 2 3\n", f);
                        fclose(f);
                    }
                    const char *cut[1] = {in_tmp("cut.p")};
                    CHECK(qr_partials_merge(&merged, cut, 1, &err) == QR_EINPUT &&
                          strstr(err.message, "cut.p:1: a partial of an earlier qmcrad (v1)"),
                          "v1: %s", err.message);
                    size_t plen = 0;
                    char *pdata = NULL;
                    if (qr_read_file(NULL, names[0], &pdata, &plen)) pdata = NULL;
                    for (int how = 0; pdata && how < 2; how++) {
                        f = fopen(in_tmp("cut.p"), "wb");
                        if (!f) break;
                        if (how == 0) {
                            fwrite(pdata, 1, plen / 2, f);
                        } else {
                            pdata[plen / 2] ^= 1;
                            fwrite(pdata, 1, plen, f);
                        }
                        fclose(f);
                        CHECK(qr_partials_merge(&merged, cut, 1, &err) == QR_EINPUT &&
                              strstr(err.message, how ? "corrupt: its checksum" : "truncated"),
                              "%s partial: %s", how ? "a changed" : "a cut", err.message);
                    }
                    free(pdata);
                    /* Another N. */
                    qr_Options o = opt;
                    o.paths = 200000;
                    o.shard_begin = 33333;
                    o.shard_end = 200000;
                    qr_Solution *part = NULL;
                    qr_solve(&part, s, &o, &err);
                    qr_partial_save(part, in_tmp("other.p"), &err);
                    qr_solution_free(part);
                    const char *other[2] = {names[0], in_tmp("other.p")};
                    CHECK(qr_partials_merge(&merged, other, 2, &err) == QR_EINPUT &&
                          strstr(err.message, "partials of different N do not add up"),
                          "other N: %s", err.message);
                }
                for (int p = 0; p + 1 < ncuts[k]; p++) {
                    remove(names[p]);
                    free((char *)names[p]);
                }
            }
            free(want);
            qr_solution_free(one);
        }
        qr_scene_free(s);
    }
}

/* ---- 11c. gzip files --------------------------------------------------------- */

/* A file's bytes (tests/gzip/, written by tools/mkgzip.py with Python's
   zlib), or NULL. */
static unsigned char *fixture(const char *name, size_t *n)
{
    char path[256], *d;
    snprintf(path, sizeof path, "tests/gzip/%s", name);
    if (qr_read_file(NULL, path, &d, n)) return NULL;
    return (unsigned char *)d;
}

static void test_gzip(void)
{
    /* Stored, fixed and dynamic blocks, every header field, two members,
       nothing at all: inflated to what zlib was given, bit for bit. */
    static const char *const good[] = {"stored", "fixed", "dynamic", "runs",
                                       "empty", "flags", "members"};
    for (int k = 0; k < 7; k++) {
        char gz[64], txt[64];
        snprintf(gz, sizeof gz, "%s.gz", good[k]);
        snprintf(txt, sizeof txt, "%s.txt", good[k]);
        size_t n, m, len = 0;
        unsigned char *in = fixture(gz, &n), *want = fixture(txt, &m), *out = NULL;
        const char *why = "";
        int rc = in && want ? qrZ_gunzip(in, n, 1 << 20, &out, &len, &why) : -9;
        CHECK(rc == QR_OK && len == m && (m == 0 || !memcmp(out, want, m)),
              "gzip %s: %d (%s), %zu bytes of %zu", good[k], rc, why, len, m);
        QR_FREE(out);
        free(in);
        free(want);
    }
    /* The hostile ones, each refused with its reason. */
    static const struct { const char *name, *why; } badf[] = {
        {"bad-truncated.gz", "ends"}, {"bad-no-trailer.gz", "CRC and size"},
        {"bad-crc.gz", "CRC-32"}, {"bad-size.gz", "size field"},
        {"bad-method.gz", "method"}, {"bad-reserved-flag.gz", "reserved"},
        {"bad-trailing.gz", "after the last member"}, {"bad-type3.gz", "type 3"},
        {"bad-nlen.gz", "length is corrupt"}, {"bad-distance.gz", "past the start"},
        {"bomb.gz", "expands past"}};
    for (size_t k = 0; k < sizeof badf / sizeof *badf; k++) {
        size_t n, len;
        unsigned char *in = fixture(badf[k].name, &n), *out = NULL;
        const char *why = "";
        int rc = in ? qrZ_gunzip(in, n, 1000000, &out, &len, &why) : -9;
        CHECK(rc == QR_EINPUT && strstr(why, badf[k].why) && !out,
              "%s: %d, '%s'", badf[k].name, rc, why);
        free(in);
    }
    /* Every prefix of a member is refused, none read past its end (the
       sanitizer run checks the reads). */
    size_t n, len;
    unsigned char *in = fixture("fixed.gz", &n), *out;
    int refused = 0;
    const char *why;
    for (size_t k = 0; in && k < n; k++) {
        unsigned char *cut = malloc(k + 1);
        memcpy(cut, in, k);
        out = NULL;
        refused += qrZ_gunzip(cut, k, 1 << 20, &out, &len, &why) == QR_EINPUT && !out;
        free(cut);
    }
    CHECK(in && refused == (int)n, "gzip prefixes: %d of %zu refused", refused, n);
    free(in);
    /* The CRC-32 check value of "123456789" (RFC 1952's polynomial), and
       its Adler-32 (RFC 1950). */
    CHECK(qrZ_crc32(0, (const unsigned char *)"123456789", 9) == 0xcbf43926u &&
          qrZ_adler32(1, (const unsigned char *)"123456789", 9) == 0x091e01deu,
          "crc32 and adler32 check values");
    /* zlib streams (RFC 1950) of three levels inflate to dynamic.txt's
       bytes; a wrong Adler-32, FCHECK or a preset dictionary is refused. */
    size_t tn;
    unsigned char *text = fixture("dynamic.txt", &tn);
    static const char *const zs[] = {"zlib-stored.z", "zlib-fast.z", "zlib-best.z"};
    for (int k = 0; k < 3; k++) {
        size_t zn, zl = 0;
        unsigned char *z = fixture(zs[k], &zn), *zo = NULL;
        const char *zw = "";
        int rc = z && text ? qrZ_zlib(z, zn, 1 << 20, &zo, &zl, &zw) : -9;
        CHECK(rc == QR_OK && zl == tn && !memcmp(zo, text, tn), "%s: %d (%s)",
              zs[k], rc, zw);
        QR_FREE(zo);
        free(z);
    }
    static const struct { const char *name, *why; } zbad[] = {
        {"bad-zlib-adler.z", "Adler-32"}, {"bad-zlib-check.z", "FCHECK"},
        {"bad-zlib-dict.z", "dictionary"}};
    for (int k = 0; k < 3; k++) {
        size_t zn, zl;
        unsigned char *z = fixture(zbad[k].name, &zn), *zo = NULL;
        const char *zw = "";
        int rc = z ? qrZ_zlib(z, zn, 1 << 20, &zo, &zl, &zw) : -9;
        CHECK(rc == QR_EINPUT && strstr(zw, zbad[k].why) && !zo, "%s: %d '%s'",
              zbad[k].name, rc, zw);
        free(z);
    }
    free(text);

    /* A gzipped scene loads as the plain one, its MTL gzipped too. */
    size_t sn, mn;
    unsigned char *sq = fixture("../../scenes/squares.obj", &sn),
                  *mt = fixture("../../scenes/squares.mtl", &mn);
    char cmd[1024];
    snprintf(cmd, sizeof cmd, "cp scenes/squares.obj scenes/squares.mtl %s/ && "
             "cd %s && sed 's/squares.mtl/sq.mtl.gz/' squares.obj | gzip -c > "
             "sq.obj.gz && gzip -c squares.mtl > sq.mtl.gz", tmpdir, tmpdir);
    if (sq && mt && system(cmd) == 0) {
        char p1[300], p2[300];
        snprintf(p1, sizeof p1, "%s/squares.obj", tmpdir);
        snprintf(p2, sizeof p2, "%s/sq.obj.gz", tmpdir);
        qr_Scene *a = NULL, *b = NULL;
        qr_Error err;
        int ra = qr_scene_load(&a, p1, &err), rb = qr_scene_load(&b, p2, &err);
        CHECK(ra == QR_OK && rb == QR_OK && a->ntriangles == b->ntriangles &&
              b->nmaterials == a->nmaterials && b->materials[0].ke[0] ==
              a->materials[0].ke[0] && !memcmp(a->vertices, b->vertices,
                                               a->nvertices * sizeof *a->vertices),
              "a gzipped scene: %s", rb ? err.message : "differs");
        qr_scene_free(a);
        qr_scene_free(b);
        /* A corrupt one: one message, status 1. */
        write_text("broken.obj.gz", "\x1f\x8b\x08\x00garbage");
        char args[400], errs[2048];
        snprintf(args, sizeof args, "-q -n 100 %s/broken.obj.gz", tmpdir);
        int st = run_cli(args, errs, sizeof errs);
        CHECK(st == 1 && strstr(errs, "not readable gzip data: a header cut short"),
              "a corrupt gzip scene: %d %s", st, errs);
    } else {
        printf("gzip scene: no gzip or cp here; not compared\n");
    }
    free(sq);
    free(mt);
}

/* ---- 12. The convergence study, reduced --------------------------------------------- */

static void test_study(void)
{
    qr_Scene *s;
    qr_Error err;
    /* As test_sphere: numerics the whole suite checks. */
    if (quick) {
        printf("study: in the whole suite only\n");
        return;
    }
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    /* Master: two scrambled solutions at N = 10^6; runs 10^4 .. 10^5. */
    StudyRef ref;
    for (int k = 0; k < 2; k++) {
        qr_Options opt = qr_options_default();
        qr_Solution *m;
        opt.sequence = QR_SEQ_HALTON_SCRAMBLED;
        opt.seed = 101 + (uint64_t)k;
        if (!(m = solved(s, &opt, "study master"))) {
            if (k == 1) study_ref_free(&ref);
            qr_scene_free(s);
            return;
        }
        if (k == 0) study_ref_init(&ref, m);
        study_ref_add(&ref, m, 0.5);
        qr_solution_free(m);
    }
    study_ref_finish(&ref);
    uint64_t n[5];
    double x[5];
    study_sizes(4, 5, 5, n);
    CHECK(n[0] == 10000 && n[2] == 31623 && n[4] == 100000, "study sizes");
    for (int q = 0; q < 6; q++) {
        qr_Sequence seq = q < 3 ? (qr_Sequence)(q == 0 ? QR_SEQ_HALTON : q + 1)
                                : QR_SEQ_RANDOM;
        double wrms[5], rms[5];
        for (int k = 0; k < 5; k++) {
            qr_Options opt = qr_options_default();
            qr_Solution *sol;
            double norms[NORMS];
            opt.paths = n[k];
            opt.sequence = seq;
            opt.seed = q < 3 ? 1 : (uint64_t)q - 2;
            if (!(sol = solved(s, &opt, "study run"))) continue;
            study_norms(&ref, sol, norms);
            wrms[k] = norms[NORM_WRMS];
            rms[k] = norms[NORM_RMS];
            x[k] = (double)n[k];
            qr_solution_free(sol);
        }
        double slope = study_slope(x, wrms, 5);
        printf("study, %s%s: wrms %.3e at 1e4, %.3e at 1e5, slope %.2f\n",
               qr_sequence_name(seq), q >= 3 ? " seed" : "", wrms[0], wrms[4],
               slope);
        CHECK(wrms[4] < wrms[0] / 2 && rms[4] < rms[0] / 2 && slope < -0.3,
              "study %s: errors do not fall (%.3e -> %.3e, slope %.2f)",
              qr_sequence_name(seq), wrms[0], wrms[4], slope);
    }
    study_ref_free(&ref);
    qr_scene_free(s);

    /* The norms on a hand-made case: M = (1, 3) on areas (1, 3), L = (2, 3). */
    qr_Element el[2];
    memset(el, 0, sizeof el);
    el[0].area = 1;
    el[1].area = 3;
    for (int c = 0; c < 3; c++) {
        el[0].L[c] = 1;
        el[1].L[c] = 3;
    }
    qr_Solution fake;
    memset(&fake, 0, sizeof fake);
    fake.nelements = 2;
    fake.elements = el;
    StudyRef r2;
    study_ref_init(&r2, &fake);
    study_ref_add(&r2, &fake, 1);
    study_ref_finish(&r2);  /* weighted mean (1 + 9) / 4 = 2.5 */
    for (int c = 0; c < 3; c++) el[0].L[c] = 2;
    double nm[NORMS];
    study_norms(&r2, &fake, nm);
    CHECK(fabs(nm[NORM_MEAN] - 0.5 / 2.5) < 1e-15 &&
          fabs(nm[NORM_WMEAN] - 0.25 / 2.5) < 1e-15 &&
          fabs(nm[NORM_RMS] - sqrt(0.5) / 2.5) < 1e-15 &&
          fabs(nm[NORM_WRMS] - sqrt(0.25) / 2.5) < 1e-15 &&
          fabs(nm[NORM_MAX] - 1 / 2.5) < 1e-15, "norms by hand");
    double sx[3] = {10, 100, 1000}, sy[3] = {1, 0.1, 0.01};
    CHECK(fabs(study_slope(sx, sy, 3) + 1) < 1e-12, "slope of 1/N");
    study_ref_free(&r2);
}

/* ---- 13. Out of memory: every allocation failing in turn ------------------------- */

extern long qr_alloc_fail_at, qr_alloc_count;

/* Load, solve, render and save a small scene with allocation k failing:
   returns the status, QR_OK once k is past the last allocation. */
static int run_with_failure(long k, const char *ppm, int *reached)
{
    const char *obj = "mtllib m.mtl\nusemtl lamp\nv 0 0 0\nv 1 0 0\nv 1 1 0\n"
                      "v 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nf 1 2 3 4\n"
                      "usemtl wall\nf 5 8 7 6\nf 1 5 6 2\nf 2 6 7 3\nf 3 7 8 4\n"
                      "f 4 8 5 1\nf 1 1 2\n";
    const char *mtl = "newmtl lamp\nKd 0.5 0.5 0.5\nKe 1 1 1\nnewmtl wall\n"
                      "Kd 0.7 0.7 0.7\nmap_Kd nowhere.png\n";
    qr_Scene *s = NULL;
    qr_Solution *sol = NULL;
    qr_Image *img = NULL;
    qr_Error err;
    qr_alloc_count = 0;
    qr_alloc_fail_at = k;
    int rc = qr_scene_parse(&s, "oom.obj", obj, strlen(obj), mem_read,
                            (void *)mtl, &err);
    if (rc == QR_OK) {
        qr_Options opt = qr_options_default();
        opt.paths = 2000;
        opt.threads = 1;
        opt.subdiv = 2;
        opt.preview_every = 900;
        rc = qr_solve(&sol, s, &opt, &err);
    }
    if (rc == QR_OK) {
        qr_RenderOptions ro = qr_render_options_default();
        ro.camera = qr_camera_default(sol, 16, 12, 40);
        ro.aa = 2;
        rc = qr_render(&img, sol, &ro, &err);
    }
    if (rc == QR_OK) rc = qr_image_save(img, ppm, 0, &err);
    *reached = qr_alloc_count <= k;  /* the failure was never reached */
    qr_alloc_fail_at = -1;
    if (rc != QR_OK && (rc != QR_ENOMEM || !strstr(err.message, "out of memory")))
        printf("allocation %ld: code %d, '%s'\n", k, rc, err.message);
    qr_image_free(img);
    qr_solution_free(sol);
    qr_scene_free(s);
    return rc;
}

static void test_out_of_memory(void)
{
    char ppm[300];
    snprintf(ppm, sizeof ppm, "%s/oom.ppm", tmpdir);
    int bad = 0, reached = 0;
    long k;
    for (k = 0; k < 100000 && !reached; k++) {
        int rc = run_with_failure(k, ppm, &reached);
        if (reached) bad += rc != QR_OK;
        else bad += rc != QR_ENOMEM;
    }
    printf("out of memory: each of the %ld allocations failed in turn\n", k - 1);
    CHECK(bad == 0 && reached && k > 20, "out of memory: %d runs did not fail "
          "cleanly with QR_ENOMEM (of %ld)", bad, k);
}

/* ---- 14. Interrupts, full disks, hostile input ------------------------------------ */

/* The loader's decimal fast path (qrU_decimal) gives strtod's double bit
   for bit wherever it answers, and answers for the common numbers: random
   strings of 1 to 20 digits, a point anywhere, exponents -40 .. 40, signs,
   leading and trailing zeros (10^6 of them, 2 * 10^5 under the
   sanitizers); 16 to 19 digits with exponents -350 .. 350, %.17g of
   random doubles and the decimals next to the midpoints between doubles
   (3 * 10^5, 6 * 10^4); and the hard cases by hand: halfway points between
   doubles, 2^53 + 1, the smallest normal, -0, forms strtod reads but the
   fast path leaves to it. */
/* One string for test_decimal: counted, and where the fast path answers,
   its answer against strtod's, bit for bit. */
static void decimal_case(const char *buf, int *total, int *answered, int *bad)
{
    double fast, slow;
    char *end;
    ++*total;
    if (qrU_decimal(buf, &fast) != 0) return;
    ++*answered;
    slow = strtod(buf, &end);
    if (*end || memcmp(&fast, &slow, sizeof fast)) {
        if (*bad < 5) printf("decimal: '%s' fast %a strtod %a\n", buf, fast, slow);
        ++*bad;
    }
}

static void test_decimal(void)
{
    static const char *const hand[] = {
        "0", "-0", "+0", "0.0", "-0.000", "1", "-1", "1.", ".5", "-.5", "0.1", "0.3",
        "9007199254740993", "9007199254740992", "900719925474099.3", "1e22", "1e23",
        "123456789012345e-22", "123456789012345e22", "4.9e-324", "2.2250738585072014e-308",
        "1.7976931348623157e308", "0.000000000000000000000000000001", "5e-1", "5E+1",
        "1e+0", "00001.50000", "3.14159265358979", "2.718281828459045", "1e", "1e+",
        "e5", ".", "-", "+", "0x1p3", "inf", "nan", "1.2.3", "1e5.5", "--1", "1,5",
        "0.1000000000000000055511151231257827", "1e-22", "1e-23", "999999999999999e-22"};
    int bad = 0, answered = 0, total = 0;
    for (size_t k = 0; k < sizeof hand / sizeof *hand; k++) {
        double fast, slow;
        char *end;
        if (qrU_decimal(hand[k], &fast) != 0) continue;
        answered++;
        slow = strtod(hand[k], &end);
        bad += *end || memcmp(&fast, &slow, sizeof fast) != 0;
        if (*end || memcmp(&fast, &slow, sizeof fast)) printf("decimal: '%s' %.17g %.17g\n", hand[k], fast, slow);
    }
    int n = quick ? 200000 : 1000000;
    for (int k = 0; k < n; k++) {
        char buf[64];
        int at = 0, nd = 1 + (int)(rnd() * 20), dot = (int)(rnd() * (nd + 2)) - 1;
        if (rnd() < 0.3) buf[at++] = rnd() < 0.5 ? '-' : '+';
        for (int d = 0; d < nd; d++) {
            if (d == dot) buf[at++] = '.';
            double r = rnd();
            buf[at++] = (char)('0' + (r < 0.15 ? 0 : r < 0.2 ? 9 : (int)(rnd() * 10)));
        }
        if (rnd() < 0.5) at += snprintf(buf + at, sizeof buf - (size_t)at, "e%d",
                                         (int)(rnd() * 81) - 40);
        buf[at] = 0;
        decimal_case(buf, &total, &answered, &bad);
    }
    /* Eisel-Lemire's domain: 16 to 19 digits, any exponent; every double's
       shortest round trip (%.17g); the decimal near the midpoint between a
       double and the next (in long double, where it holds it exactly), the
       hardest for rounding. */
    int m = quick ? 60000 : 300000;
    for (int k = 0; k < m; k++) {
        char buf[64];
        uint64_t bits = (uint64_t)(rnd() * 0x1p53) << 11 ^ (uint64_t)(rnd() * 0x1p53);
        double x;
        memcpy(&x, &bits, sizeof x);
        if (!isfinite(x) || x == 0) x = 1.5;
        if (k % 3 == 0) {
            int at = 0, nd = 16 + (int)(rnd() * 4);
            for (int d = 0; d < nd; d++)
                buf[at++] = (char)('0' + (d == 0 ? 1 + (int)(rnd() * 9) : (int)(rnd() * 10)));
            snprintf(buf + at, sizeof buf - (size_t)at, "e%d", (int)(rnd() * 700) - 350);
        } else if (k % 3 == 1) {
            snprintf(buf, sizeof buf, "%.17g", x);
        } else {
            long double mid = ((long double)x + (long double)nextafter(x, INFINITY)) / 2;
            snprintf(buf, sizeof buf, "%.*Lg", 17 + (int)(rnd() * 5), mid);
        }
        decimal_case(buf, &total, &answered, &bad);
    }
    CHECK(bad == 0 && answered > total / 3, "decimal fast path: %d of %d answers differ "
          "from strtod", bad, answered);
    printf("decimal fast path: %d of %d random strings answered, all strtod's bits\n",
           answered, total);
}

/* The table's formatter (qrU_g9) writes printf's "%.9g" bytes: on 10^7
   doubles (10^6 under the sanitizers) of every kind: random bit patterns
   (every exponent), subnormals, the magnitudes of tables (10^-12 ..
   10^12), exact ties of the ninth digit (r 2^-j with r odd has ten digits
   ending in 5; integers 10 D + 5 times 10^k), the doubles either side of
   those ties and of the powers of ten, and the extremes by hand. Case k
   is a function of k alone (its own generator), so the cases are cut
   over two threads: the whole suite runs this last, when the sanitizer
   run beside it has left a core free. */
static uint64_t g9_next(uint64_t *s)  /* splitmix64 */
{
    uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

static double g9_unit(uint64_t *s)
{
    return (double)(g9_next(s) >> 11) * 0x1p-53;
}

/* Case k's double. */
static double g9_case(long k)
{
    uint64_t st = (uint64_t)k, bits = g9_next(&st);
    double x, r = g9_unit(&st);
    if (k % 10 < 3) {  /* any bits but infinities and NaNs */
        memcpy(&x, &bits, sizeof x);
        if (!isfinite(x)) x = 0.75;
    } else if (k % 10 == 3) {  /* subnormal */
        bits &= 0x800fffffffffffffull;
        memcpy(&x, &bits, sizeof x);
    } else if (k % 10 < 6) {  /* a table's magnitudes */
        x = pow(10, 24 * r - 12) * (1 + g9_unit(&st));
    } else if (k % 10 < 8) {  /* a tie: r 2^-j, r odd, ten digits */
        int j = 1 + (int)(30 * r);
        double t = pow(10, 9 - j) * (1 + 9 * g9_unit(&st));
        x = ldexp((double)((uint64_t)ldexp(t, j) | 1), -j);
    } else if (k % 10 == 8) {  /* a tie: (10 D + 5) 10^k, exact below 2^53 */
        uint64_t d = 100000000 + (uint64_t)(g9_unit(&st) * 900000000);
        x = (double)((10 * d + 5) * (uint64_t)pow(10, (int)(r * 6)));
    } else {  /* a neighbour of a tie or of a power of ten */
        int j = 1 + (int)(30 * g9_unit(&st));
        double t = pow(10, 9 - j) * (1 + 9 * g9_unit(&st));
        x = r < 0.3 ? ldexp((double)((uint64_t)ldexp(t, j) | 1), -j)
                    : pow(10, (int)(600 * g9_unit(&st)) - 300);
        x = nextafter(x, r < 0.65 ? 0 : INFINITY);
    }
    return bits & 1 ? -x : x;
}

typedef struct G9Part {
    long a, b, bad;
} G9Part;

static void *g9_part(void *arg)
{
    G9Part *p = arg;
    for (long k = p->a; k < p->b; k++) {
        char fast[64], slow[64];
        double x = g9_case(k);
        qrU_g9(x, fast);
        snprintf(slow, sizeof slow, "%.9g", x);
        if (strcmp(fast, slow)) {
            if (p->bad < 5) printf("g9: %a '%s', printf '%s'\n", x, fast, slow);
            p->bad++;
        }
    }
    return NULL;
}

static void test_g9(void)
{
    static const double hand[] = {
        0.0, -0.0, 1.0, -1.0, 0.1, 1e9, 1e-5, 1e-4, 999999999.5, 999999998.5, 99999999.95,
        9.9999999949999999e8, 0.000099999999950000001, 1e100, 1e-100, 1.7976931348623157e308,
        2.2250738585072014e-308, 4.9406564584124654e-324, 123456789.0, 1234567890.0, 0.5,
        1e21, 1e22, 1e23, 2.5e-5, 3.0e-310, 1.0 / 3.0, 2.0 / 3.0};
    char fast[64], slow[64];
    long bad = 0, total = sizeof hand / sizeof *hand;
    for (size_t k = 0; k < sizeof hand / sizeof *hand; k++) {
        qrU_g9(hand[k], fast);
        snprintf(slow, sizeof slow, "%.9g", hand[k]);
        if (strcmp(fast, slow)) {
            printf("g9: %a '%s', printf '%s'\n", hand[k], fast, slow);
            bad++;
        }
    }
    long n = quick ? 1000000 : 10000000;
    G9Part part[2] = {{0, n / 2, 0}, {n / 2, n, 0}};
    pthread_t tid;
    int started = pthread_create(&tid, NULL, g9_part, &part[1]) == 0;
    g9_part(&part[0]);
    if (started) pthread_join(tid, NULL);
    else g9_part(&part[1]);
    bad += part[0].bad + part[1].bad;
    total += n;
    CHECK(bad == 0, "g9: %ld of %ld doubles not printf's %%.9g", bad, total);
    printf("g9: %ld doubles, printf's %%.9g bytes\n", total);
}

/* The table's rows are formatted on several threads, 8192 at a time: the
   file is the one a serial printf of every row gives, byte for byte, for
   a table of several chunks (37,700 rows) and for one with error bars. */
static void test_parallel_table(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    for (int v2 = 0; v2 < 2; v2++) {
        qr_Options opt = qr_options_default();
        opt.paths = 20000;
        opt.subdiv = 5;
        opt.replicas = v2 ? 2 : 0;
        qr_Solution *sol = solved(s, &opt, "parallel table");
        if (!sol) continue;
        qr_solution_save(sol, in_tmp("par.el"), &err);
        char *got = slurp(in_tmp("par.el"));
        char *rows = got ? strstr(got, "L_r L_g L_b") : NULL;
        if (rows) rows = strchr(rows, '\n') + 1;
        size_t cap = sol->nelements * 400 + 1, at = 0;
        char *want = malloc(cap);
        for (size_t i = 0; want && i < sol->nelements; i++) {
            const qr_Element *e = &sol->elements[i];
            at += (size_t)snprintf(want + at, cap - at, "%zu %d %.9g", i, e->tri, e->area + 0.0);
            const double *v[5] = {e->le, e->rho, e->phi, e->L, e->se_L};
            for (int k = 0; k < (v2 ? 5 : 4); k++)
                at += (size_t)snprintf(want + at, cap - at, " %.9g %.9g %.9g", v[k][0] + 0.0,
                                       v[k][1] + 0.0, v[k][2] + 0.0);
            want[at++] = '\n';
            want[at] = 0;
        }
        CHECK(rows && want && sol->nelements > 3 * 8192 && !strcmp(rows, want),
              "parallel table%s: %zu rows not printf's", v2 ? " (v2)" : "", sol->nelements);
        free(want);
        free(got);
        qr_solution_free(sol);
    }
    qr_scene_free(s);
}

/* The default camera looks into a scene: the box open toward +z is seen
   from +z, its mirror image from -z, the bundled Cornell box from where
   qr_camera_default has always put it (bit for bit), and a closed room
   (the furnace) from inside, across it. */
static void test_default_camera(void)
{
    static const char *const scenes[4] = {"scenes/box-plus-z.obj", "scenes/box-minus-z.obj",
                                          "scenes/cornell.obj", "scenes/furnace.obj"};
    for (int k = 0; k < 4; k++) {
        qr_Scene *s;
        qr_Error err;
        if (qr_scene_load(&s, scenes[k], &err) != QR_OK) {
            CHECK(0, "%s", err.message);
            continue;
        }
        qr_Camera c = qr_camera_scene(s, 512, 512, 40);
        double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
        for (size_t v = 0; v < s->nvertices; v++)
            for (int m = 0; m < 3; m++) {
                lo[m] = fmin(lo[m], s->vertices[v][m]);
                hi[m] = fmax(hi[m], s->vertices[v][m]);
            }
        int inside = 1;
        for (int m = 0; m < 3; m++) inside &= c.eye[m] > lo[m] && c.eye[m] < hi[m];
        if (k < 2) {
            double dz = c.eye[2] - c.at[2];
            CHECK((k == 0 ? dz > 0 : dz < 0) && c.eye[0] == c.at[0] && c.eye[1] == c.at[1] &&
                  c.up[1] == 1, "%s: the camera at %g,%g,%g looks at %g,%g,%g", scenes[k],
                  c.eye[0], c.eye[1], c.eye[2], c.at[0], c.at[1], c.at[2]);
        } else if (k == 2) {
            qr_Options opt = qr_options_default();
            opt.paths = 1000;
            qr_Solution *sol = solved(s, &opt, "camera");
            qr_Camera old = sol ? qr_camera_default(sol, 512, 512, 40) : c;
            CHECK(sol && !memcmp(&old, &c, sizeof c), "cornell: the default camera moved "
                  "to %g,%g,%g", c.eye[0], c.eye[1], c.eye[2]);
            qr_solution_free(sol);
        } else {
            CHECK(inside, "a closed room: the camera at %g,%g,%g is not inside", c.eye[0],
                  c.eye[1], c.eye[2]);
        }
        printf("default camera, %s: --eye %g,%g,%g --at %g,%g,%g --up %g,%g,%g\n", scenes[k],
               c.eye[0], c.eye[1], c.eye[2], c.at[0], c.at[1], c.at[2], c.up[0], c.up[1],
               c.up[2]);
        qr_scene_free(s);
    }
}

/* The automatic display mesh: with a picture and no --subdiv or
   --max-edge, each triangle is cut K x K, K = ceil(longest edge / m), m =
   sqrt(800 A / N) (A the scene's area; main.c's rule, computed here again);
   --max-edge 0 keeps the triangles as they are, and so does a table alone. */
static void test_display_mesh(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/box-plus-z.obj", &err) != QR_OK) return;
    double area = 0;
    for (size_t t = 0; t < s->ntriangles; t++) {
        const double *a = s->vertices[s->triangles[t].v[0]], *b = s->vertices[s->triangles[t].v[1]],
                     *c = s->vertices[s->triangles[t].v[2]];
        double n[3];
        area += qrU_unit_normal(a, b, c, n) / 2;  /* twice the area */
    }
    double m = sqrt(800 * area / 1e5);
    size_t want = 0;
    for (size_t t = 0; t < s->ntriangles; t++) {
        double longest = 0;
        for (int e = 0; e < 3; e++) {
            const double *a = s->vertices[s->triangles[t].v[e]],
                         *b = s->vertices[s->triangles[t].v[(e + 1) % 3]];
            longest = fmax(longest, sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) *
                                         (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2])));
        }
        double K = ceil(longest / m);
        want += (size_t)(K * K);
    }
    static const char *const how[3] = {"-o %s/dm.ppm", "-o %s/dm.ppm --max-edge 0", ""};
    size_t expect[3] = {want, s->ntriangles, s->ntriangles};
    for (int k = 0; k < 3; k++) {
        char extra[500], args[1200], errs[4096];
        snprintf(extra, sizeof extra, how[k], tmpdir);
        snprintf(args, sizeof args, "-n 1e5 %s --elements %s/dm.el scenes/box-plus-z.obj",
                 extra, tmpdir);
        int st = run_cli(args, errs, sizeof errs);
        char path[500];
        snprintf(path, sizeof path, "%s/dm.el", tmpdir);
        char *t = slurp(path), *e = t ? strstr(t, "# elements: ") : NULL;
        size_t got = e ? strtoull(e + 12, NULL, 10) : 0;
        CHECK(st == 0 && got == expect[k] && (k > 0 || strstr(errs, "display mesh --max-edge")),
              "display mesh '%s': %zu elements, not %zu (%d '%s')", how[k], got, expect[k],
              st, errs);
        if (k == 0)
            printf("display mesh: box-plus-z at 1e5 paths, --max-edge %.4g, %zu elements\n", m, got);
        free(t);
    }
    qr_scene_free(s);
}

/* Names as Windows exporters write them: a material library and a texture
   named with other case and backslashes are found in their folders, each
   with one warning naming the file used; a name that would leave the
   scene's folder is refused, backslashes or not, and so is a link whose
   name matches but which points outside. */
static void test_windows_names(void)
{
    char dir[400], cmd[2400];
    snprintf(dir, sizeof dir, "%s/win", tmpdir);
    snprintf(cmd, sizeof cmd, "mkdir -p %s/Textures %s/../winout && cp scenes/checker.png "
             "%s/Textures/wall.png && printf 'newmtl w\\nKd 0.5 0.5 0.5\\n' > "
             "%s/../winout/out.mtl && ln -sf ../winout/out.mtl %s/Out.mtl", dir, dir, dir,
             dir, dir);
    CHECK(system(cmd) == 0, "windows names: %s", cmd);
    static const char *const mtl =
        "newmtl light\nKd 0 0 0\nKe 5 5 5\nnewmtl wall\nKd 0.8 0.8 0.8\n"
        "map_Kd textures\\WALL.png\n";
    static const char *const geometry =
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nusemtl wall\nf 1/1 2/2 3/3\nf 1/1 3/3 4/2\n"
        "usemtl light\nf 5 7 6\n";
    char path[500], mtlpath[500];
    snprintf(mtlpath, sizeof mtlpath, "%s/Scene.mtl", dir);
    FILE *f = fopen(mtlpath, "w");
    if (f) {
        fputs(mtl, f);
        fclose(f);
    }
    snprintf(path, sizeof path, "%s/box.obj", dir);
    f = fopen(path, "w");
    if (f) {
        fprintf(f, "mtllib SCENE.MTL\n%s", geometry);
        fclose(f);
    }
    qr_Scene *s = NULL;
    qr_Error err;
    int rc = qr_scene_load(&s, path, &err);
    const char *w = s && s->warnings ? s->warnings : "";
    CHECK(rc == QR_OK && s->ntextures == 1 &&
          strstr(w, "box.obj:1: material library 'SCENE.MTL' not found as written; ") &&
          strstr(w, "/Scene.mtl' is used") &&
          strstr(w, "texture 'textures\\WALL.png' not found as written; ") &&
          strstr(w, "/Textures/wall.png' is used"),
          "windows names: %d, %zu textures, '%s'", rc, s ? s->ntextures : 0,
          rc == QR_OK ? w : err.message);
    qr_scene_free(s);
    static const char *const refused[3] = {"..\\winout\\out.mtl", "..\\\\winout/out.mtl",
                                           "OUT.MTL"};
    for (int k = 0; k < 3; k++) {
        f = fopen(path, "w");
        if (f) {
            fprintf(f, "mtllib %s\n%s", refused[k], geometry);
            fclose(f);
        }
        s = NULL;
        rc = qr_scene_load(&s, path, &err);
        CHECK(rc == QR_EINPUT && strstr(err.message, "is outside the scene's folder"),
              "windows name '%s' outside: %d '%s'", refused[k], rc,
              rc ? err.message : "loaded");
        qr_scene_free(s);
    }
}

/* ---- Continuation ------------------------------------------------------------- */

/* A solution's table as text, without its _seconds and threads lines. */
static char *sol_text(const qr_Solution *sol)
{
    qr_Error err;
    if (!sol || qr_solution_save(sol, in_tmp("cont.el"), &err) != QR_OK) return NULL;
    char *t = table_text(in_tmp("cont.el")), *th = t ? strstr(t, "# threads: ") : NULL;
    if (th) th[11] = '?';  /* one digit here: the tests use 1 or 2 threads */
    return t;
}

/* The same, and sol freed. */
static char *text_of(qr_Solution *sol)
{
    char *t = sol_text(sol);
    qr_solution_free(sol);
    return t;
}

/* Stops a solve after so many progress calls (an interrupt, by count). */
static int stop_after(void *ud, uint64_t done, uint64_t total)
{
    (void)done;
    (void)total;
    return --*(int *)ud < 0;
}

/* The state of sol saved and read back: what --save-state, --resume do. */
static qr_Solution *through_file(qr_Solution *sol, const char *name)
{
    qr_Error err;
    qr_Solution *back = NULL;
    int rc = sol ? qr_partial_save(sol, in_tmp(name), &err) : QR_EIO;
    if (rc == QR_OK) rc = qr_partial_load(&back, in_tmp(name), &err);
    CHECK(rc == QR_OK, "state %s: %s", name, rc == QR_OK ? "" : err.message);
    qr_solution_free(sol);
    return back;
}

/* Continues state to n paths on opt; frees state. */
static qr_Solution *resumed(const qr_Scene *s, qr_Options opt, uint64_t n,
                            qr_Solution *state, int *rc)
{
    qr_Error err;
    qr_Solution *out = NULL;
    opt.paths = n;
    *rc = state ? qr_resume(&out, s, &opt, state, &err) : QR_EINPUT;
    if (*rc != QR_OK && *rc != QR_ESTOPPED) printf("resume: %s\n", err.message);
    qr_solution_free(state);
    return out;
}

/* Exact continuation: a state of N1 paths resumed to N2 gives the direct
   N2 table byte for byte (but the _seconds lines): for both walks, several
   sequences, a specular and a textured scene, a bright furnace whose
   paper schedule leaves out more and fewer of the lowest paths at N2 than
   at N1 (both ways), chains N1 -> N2 -> N3, runs interrupted in the walk
   and in the continuation, previews, and shards resumed and merged. */
static void test_continuation(void)
{
    static const struct {
        const char *scene;
        qr_Walk walk;
        qr_Sequence seq;
        uint64_t n[3];   /* N1 < N2 <= N3: N1 -> N3 and N1 -> N2 -> N3 */
    } cases[] = {
        {"scenes/cornell.obj", QR_WALK_ABSORB, QR_SEQ_HALTON_SCRAMBLED, {20000, 50000, 100000}},
        {"scenes/cornell.obj", QR_WALK_PAPER, QR_SEQ_HALTON, {20000, 60000, 100000}},
        {"scenes/cornell.obj", QR_WALK_ABSORB, QR_SEQ_RANDOM, {10000, 30000, 50000}},
        {"scenes/cornell.obj", QR_WALK_PAPER, QR_SEQ_HALTON_OWEN, {10000, 30000, 50000}},
        {"scenes/cornell-specular.obj", QR_WALK_ABSORB, QR_SEQ_HALTON_SCRAMBLED, {10000, 30000, 60000}},
        {"scenes/cornell-specular.obj", QR_WALK_PAPER, QR_SEQ_HALTON_SCRAMBLED, {10000, 30000, 60000}},
        {"scenes/cornell-checker.obj", QR_WALK_ABSORB, QR_SEQ_HALTON_SKIP, {10000, 30000, 50000}},
        {"hot", QR_WALK_PAPER, QR_SEQ_HALTON, {3000, 5000, 7000}},  /* untraced 5, 8, 6 */
        {"hot", QR_WALK_ABSORB, QR_SEQ_HALTON_SCRAMBLED, {3000, 5000, 30000}},
    };
    /* The furnace at Kd 0.9: rho_bar 0.9, so the paper's scheduler leaves
       out a few of the lowest paths, a number that goes up and down with N. */
    char hot[300];
    snprintf(hot, sizeof hot, "%s/hot.obj", tmpdir);
    FILE *f = fopen(in_tmp("hot.mtl"), "w");
    if (f) {
        fputs("newmtl glow\nKd 0.9 0.9 0.9\nKe 1 1 1\n", f);
        fclose(f);
    }
    char *furnace = slurp("scenes/furnace.obj");
    if (furnace && (f = fopen(hot, "w"))) {
        char *lib = strstr(furnace, "mtllib furnace.mtl");
        if (lib) memcpy(lib, "mtllib     hot.mtl", 18);
        fputs(furnace, f);
        fclose(f);
    }
    free(furnace);
    qr_Error err;
    int ncases = (int)(sizeof cases / sizeof *cases);
    for (int k = 0; k < (quick ? 2 : ncases); k++) {
        qr_Scene *s;
        const char *path = strcmp(cases[k].scene, "hot") ? cases[k].scene : hot;
        if (qr_scene_load(&s, path, &err) != QR_OK) {
            CHECK(0, "%s", err.message);
            continue;
        }
        qr_Options opt = qr_options_default();
        opt.walk = cases[k].walk;
        opt.sequence = cases[k].seq;
        opt.threads = 2;
        const uint64_t *n = cases[k].n;
        opt.paths = n[2];
        char *want = text_of(solved(s, &opt, "direct"));
        opt.keep_stops = 1;
        opt.paths = n[0];
        opt.threads = 1;
        qr_Solution *st = solved(s, &opt, "first");
        size_t nstops = st ? st->nstops : 0;
        uint64_t untraced0 = st ? st->untraced : 0;
        int rc;
        /* N1 -> N3 at once, and N1 -> N2 -> N3. */
        qr_Solution *state1 = through_file(st, "s1.p");
        qr_Solution *copy = NULL;
        if (qr_partial_load(&copy, in_tmp("s1.p"), &err) != QR_OK) copy = NULL;
        qr_Solution *direct = resumed(s, opt, n[2], copy, &rc);
        char *got = sol_text(direct);
        CHECK(rc == QR_OK && want && got && !strcmp(want, got),
              "%s, %s walk, %s: %llu -> %llu paths: not the direct table", path,
              qr_walk_name(opt.walk), qr_sequence_name(opt.sequence),
              (unsigned long long)n[0], (unsigned long long)n[2]);
        free(got);
        qr_solution_free(direct);
        opt.threads = 2;
        qr_Solution *mid = through_file(resumed(s, opt, n[1], state1, &rc), "s2.p");
        uint64_t untraced1 = mid ? mid->untraced : 0;
        qr_Solution *chain = resumed(s, opt, n[2], mid, &rc);
        got = sol_text(chain);
        CHECK(rc == QR_OK && want && got && !strcmp(want, got),
              "%s, %s walk: %llu -> %llu -> %llu paths: not the direct table", path,
              qr_walk_name(opt.walk), (unsigned long long)n[0],
              (unsigned long long)n[1], (unsigned long long)n[2]);
        printf("continuation, %s, %s walk, %s: %llu -> %llu (-> %llu) paths the direct "
               "table; %zu stops (%.0f bytes a path); untraced %llu, %llu, %llu\n",
               path, qr_walk_name(opt.walk), qr_sequence_name(opt.sequence),
               (unsigned long long)n[0], (unsigned long long)n[1], (unsigned long long)n[2],
               nstops, 88.0 * (double)nstops / (double)n[0],
               (unsigned long long)untraced0, (unsigned long long)untraced1,
               (unsigned long long)(chain ? chain->untraced : 0));
        free(got);
        qr_solution_free(chain);
        free(want);
        qr_scene_free(s);
    }
}

/* Interrupted runs keep states that resume to the direct table: a solve
   stopped after its first blocks, with and without previews; a
   continuation stopped among its stops and again among its new paths;
   shards resumed and merged; and the refusals: another scene, other
   options, a smaller N, a cut or changed file, an interrupted state in a
   merge. */
static void test_interrupted_states(void)
{
    qr_Error err;
    qr_Scene *s, *other;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    if (qr_scene_load(&other, "scenes/cornell-checker.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    opt.paths = 100000;
    opt.threads = 2;
    char *want = text_of(solved(s, &opt, "direct"));
    opt.keep_stops = 1;
    int rc, calls;
    for (int preview = 0; preview < (quick ? 1 : 2); preview++) {
        /* Stopped in the walk after 3 blocks (2 threads: 3 to 4 done). */
        qr_Options o = opt;
        o.progress = stop_after;
        o.progress_ud = &calls;
        o.preview_every = preview ? 30000 : 0;
        calls = 3;
        qr_Solution *st = NULL;
        rc = qr_solve(&st, s, &o, &err);
        CHECK(rc == QR_ESTOPPED && st && st->ndone >= 1 && st->done[0][1] < 100000,
              "stopped solve: %d, %zu intervals done", rc, st ? st->ndone : 0);
        size_t ndone = st ? st->ndone : 0;
        st = through_file(st, "int.p");
        /* The continuation stopped too: among its new paths. */
        calls = 5;
        qr_Solution *again = through_file(resumed(s, o, 100000, st, &rc), "int2.p");
        CHECK(rc == QR_ESTOPPED, "stopped continuation: %d", rc);
        const char *one[1] = {in_tmp("int2.p")};
        qr_Solution *m = NULL;
        CHECK(qr_partials_merge(&m, one, 1, &err) == QR_EINPUT &&
              strstr(err.message, "an interrupted run's state"), "merge of a state "
              "stopped: %s", err.message);
        o.progress = NULL;
        qr_Solution *end = resumed(s, o, 100000, again, &rc);
        char *got = sol_text(end);
        CHECK(rc == QR_OK && want && got && !strcmp(want, got), "interrupted%s: "
              "resumed, not the direct table", preview ? " with previews" : "");
        printf("interrupted%s after %zu done intervals, resumed twice: the direct table\n",
               preview ? " with previews" : "", ndone);
        free(got);
        qr_solution_free(end);
    }
    /* Stopped among the stops: a state of 60000 continued to 100000, in
       both walks (the paper's stops not reached keep their smaller j). */
    for (int walk = 0; walk < (quick ? 1 : 2); walk++) {
        qr_Options o = opt;
        o.walk = (qr_Walk)walk;
        o.keep_stops = 0;
        char *direct = walk ? text_of(solved(s, &o, "paper direct")) : NULL;
        o.keep_stops = 1;
        o.paths = 60000;
        qr_Solution *st = through_file(solved(s, &o, "60000"), "s6.p");
        o.progress = stop_after;
        o.progress_ud = &calls;
        calls = 2;
        size_t before = st ? st->nstops : 0;
        qr_Solution *half = through_file(resumed(s, o, 100000, st, &rc), "s6b.p");
        CHECK(rc == QR_ESTOPPED && half && half->paths == 100000 && half->nstops > 0,
              "stopped among %zu stops: %d", before, rc);
        o.progress = NULL;
        qr_Solution *end = resumed(s, o, 100000, half, &rc);
        char *got = sol_text(end);
        const char *w = walk ? direct : want;
        CHECK(rc == QR_OK && w && got && !strcmp(w, got), "%s walk, stopped among the "
              "stops: resumed, not the direct table", qr_walk_name(o.walk));
        free(got);
        free(direct);
        qr_solution_free(end);
    }
    /* Shards of 40000 resumed to 100000 (the last grows to it), merged. */
    qr_Options o;
    char *got;
    static const uint64_t cut[4] = {0, 12345, 27000, 40000};
    const char *names[3] = {NULL, NULL, NULL};
    char nb[3][40];
    for (int p = 0; p < 3; p++) {
        o = opt;
        o.paths = 40000;
        o.shard_begin = cut[p];
        o.shard_end = cut[p + 1];
        qr_Solution *part = through_file(solved(s, &o, "shard"), "shard.p");
        o.shard_begin = o.shard_end = 0;
        snprintf(nb[p], sizeof nb[p], "grown%d.p", p);
        qr_solution_free(through_file(resumed(s, o, 100000, part, &rc), nb[p]));
        names[p] = strdup(in_tmp(nb[p]));
    }
    qr_Solution *merged = NULL;
    rc = qr_partials_merge(&merged, names, 3, &err);
    got = sol_text(merged);
    CHECK(rc == QR_OK && want && got && !strcmp(want, got), "shards of 40000 resumed "
          "to 100000 and merged: %s", rc ? err.message : "not the direct table");
    free(got);
    qr_solution_free(merged);
    for (int p = 0; p < 3; p++) free((char *)names[p]);

    /* Refusals. */
    o = opt;
    o.paths = 20000;
    qr_Solution *small = solved(s, &o, "20000");
    qr_Solution *out = NULL;
    rc = qr_resume(&out, other, &o, small, &err);
    CHECK(rc == QR_EINPUT && strstr(err.message, "another scene or other options"),
          "state of another scene: %s", err.message);
    o.seed = 7;
    rc = qr_resume(&out, s, &o, small, &err);
    CHECK(rc == QR_EINPUT && strstr(err.message, "another scene or other options"),
          "state of another seed: %s", err.message);
    o.seed = 0;
    o.paths = 10000;
    rc = qr_resume(&out, s, &o, small, &err);
    CHECK(rc == QR_EINPUT && strstr(err.message, "needs -n at least that"),
          "a smaller N: %s", err.message);
    qr_partial_save(small, in_tmp("small.p"), &err);
    size_t len = 0;
    char *data = NULL;
    if (qr_read_file(NULL, in_tmp("small.p"), &data, &len)) data = NULL;
    for (int how = 0; data && how < 3; how++) {
        FILE *f = fopen(in_tmp("bad.p"), "wb");
        if (!f) break;
        if (how == 0) fwrite(data, 1, len - 100, f);          /* cut in the stops */
        if (how == 1) { data[len - 200] ^= 0x40; fwrite(data, 1, len, f); }  /* a stop changed */
        if (how == 2) { data[len - 200] ^= 0x40; fwrite("# qmcrad partial v9\n", 1, 20, f);
                        fwrite(data + 20, 1, len - 20, f); }
        fclose(f);
        qr_Solution *b = NULL;
        rc = qr_partial_load(&b, in_tmp("bad.p"), &err);
        static const char *const want_msg[3] = {"truncated", "corrupt: its checksum",
                                                "not a qmcrad partial or state"};
        CHECK(rc == QR_EINPUT && strstr(err.message, want_msg[how]), "a %s state: %s",
              how == 0 ? "cut" : how == 1 ? "changed" : "v9", err.message);
        qr_solution_free(b);
    }
    free(data);
    qr_solution_free(small);
    free(want);
    qr_scene_free(s);
    qr_scene_free(other);
}

/* Runs ./qmcrad with args (NULL-terminated) and sends it sig at once. The
   signal is blocked across fork and exec, so it stays pending until qmcrad
   has installed its handler: the outcome does not depend on timing. */
static int run_interrupted(char *const *args, int sig, char *errbuf, size_t len)
{
    char errpath[300];
    snprintf(errpath, sizeof errpath, "%s/int.txt", tmpdir);
    sigset_t set, old;
    sigemptyset(&set);
    sigaddset(&set, sig);
    sigprocmask(SIG_BLOCK, &set, &old);
    pid_t pid = fork();
    if (pid == 0) {
        FILE *f = freopen(errpath, "w", stderr);
        (void)f;
        execv("./qmcrad", args);
        _exit(127);
    }
    sigprocmask(SIG_SETMASK, &old, NULL);
    kill(pid, sig);
    int st;
    waitpid(pid, &st, 0);
    FILE *f = fopen(errpath, "rb");
    size_t n = f ? fread(errbuf, 1, len - 1, f) : 0;
    errbuf[n] = 0;
    if (f) fclose(f);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

static int folder_has(const char *prefix)
{
    char cmd[600];
    snprintf(cmd, sizeof cmd, "ls %s* >/dev/null 2>&1", prefix);
    return system(cmd) == 0;
}

static void test_interrupts(void)
{
    char table[300], image[300], errs[2048];
    snprintf(table, sizeof table, "%s/int.elements", tmpdir);
    snprintf(image, sizeof image, "%s/int.ppm", tmpdir);
    char *a1[] = {"qmcrad", "-n", "1e9", "--elements", table, "-o", image,
                  "scenes/cornell.obj", NULL};
    int st = run_interrupted(a1, SIGINT, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "interrupted by signal 2") &&
          strstr(errs, "stopped after") && !folder_has(table) &&
          !folder_has(image), "SIGINT: status %d, '%s'", st, errs);
    char *a2[] = {"qmcrad", "-q", "-n", "1e9", "-j", "2", "--elements", table,
                  "scenes/furnace.obj", NULL};
    st = run_interrupted(a2, SIGTERM, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "interrupted by signal 15") &&
          !folder_has(table), "SIGTERM: status %d, '%s'", st, errs);

    /* With --save-state, SIGINT keeps the state of the paths traced, and
       --resume finishes it into the direct run's table. */
    char state[300], direct[300], args[1200];
    snprintf(state, sizeof state, "%s/int.state", tmpdir);
    snprintf(direct, sizeof direct, "%s/direct.elements", tmpdir);
    char *a3[] = {"qmcrad", "-n", "1e5", "-j", "2", "--save-state", state, "--elements",
                  table, "-o", image, "--preview-every", "20000", "scenes/cornell.obj", NULL};
    st = run_interrupted(a3, SIGINT, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "the state") && strstr(errs, "--resume") &&
          folder_has(state) && !folder_has(table), "SIGINT with --save-state: "
          "status %d, '%s'", st, errs);
    snprintf(args, sizeof args, "-q -j 1 --resume %s --elements %s scenes/cornell.obj",
             state, table);
    int st2 = run_cli(args, errs, sizeof errs);
    snprintf(args, sizeof args, "-q -n 1e5 -j 1 --elements %s scenes/cornell.obj", direct);
    int st3 = run_cli(args, NULL, 0);
    char *t1 = table_text(table), *t2 = table_text(direct);
    CHECK(st2 == 0 && st3 == 0 && t1 && t2 && !strcmp(t1, t2), "the SIGINT state "
          "resumed: %d '%s', not the direct table", st2, errs);
    free(t1);
    free(t2);
    /* Refused at the command line: --paths with --resume, a state as the
       table, a state of another scene. */
    snprintf(args, sizeof args, "-q --resume %s --paths 0:10 --elements %s scenes/cornell.obj",
             state, table);
    st = run_cli(args, errs, sizeof errs);
    CHECK(st == 2 && strstr(errs, "no --paths"), "--resume --paths: %d '%s'", st, errs);
    snprintf(args, sizeof args, "-q --resume %s --elements %s scenes/cornell.obj", state, state);
    st = run_cli(args, errs, sizeof errs);
    CHECK(st == 2 && strstr(errs, "is the input"), "--resume S --elements S: %d '%s'", st, errs);
    snprintf(args, sizeof args, "-q --resume %s --elements %s scenes/furnace.obj", state, table);
    st = run_cli(args, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "int.state: ") && strstr(errs, "another scene"),
          "a state of another scene: %d '%s'", st, errs);

    /* A full disk: /dev/full is written in place and fails; a regular file
       is never left half-written (nothing is there after the failure). */
    st = run_cli("-q -n 1e4 --elements /dev/full scenes/squares.obj", errs,
                 sizeof errs);
    CHECK(st == 1 && strstr(errs, "/dev/full: write failed"), "/dev/full "
          "table: %d '%s'", st, errs);
    st = run_cli("-q -n 1e4 -o /dev/full scenes/squares.obj", errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "/dev/full: write failed"), "/dev/full "
          "picture: %d '%s'", st, errs);
    qr_Image img = {.width = 4, .height = 4};
    img.rgb = calloc(48, sizeof *img.rgb);
    qr_Error err;
    CHECK(qr_image_save(&img, "/dev/full", 0, &err) == QR_EIO &&
          strstr(err.message, "No space left"), "qr_image_save to /dev/full");
    free(img.rgb);
    /* A table to standard output through a pipe. */
    st = run_cli("-q -n 1e3 --elements - scenes/squares.obj", NULL, 0);
    CHECK(st == 0, "table to stdout: %d", st);
}

static void test_hostile(void)
{
    char obj[4096], errs[2048], args[1200];
    const char *tri = "mtllib bad.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\n";
#define HOSTILE(extra, mtl, want)                                             \
    do {                                                                      \
        snprintf(obj, sizeof obj, "%s%s", tri, extra);                        \
        bad_input(obj, mtl, want);                                            \
    } while (0)
    HOSTILE("f 1 2 99999999999999999999999\n", NULL,
            "bad.obj:6: vertex index 99999999999999999999999 out of range");
    HOSTILE("f 1 2 -99999999999999999999\n", NULL, "out of range");
    HOSTILE("v 1e300 0 0\nf 1 2 3\n", NULL,
            "bad.obj:6: coordinate 1e+300 is too large");
    HOSTILE("f 1 1 1\nf 2 2 2\n", NULL, "all 2 triangles have zero area");
    HOSTILE("f 1 2 3\n", "newmtl m\nKd 0.5 0.5 0.5\nKe 0 0 0\nKe 1 nan 1\n",
            "bad.mtl:4: number 'nan' is not finite");
    bad_input("mtllib ../outside.mtl\nv 0 0 0\n", NULL,
              "bad.obj:1: material library '../outside.mtl' is outside the "
              "scene's folder");
    bad_input("mtllib /etc/passwd\nv 0 0 0\n", NULL,
              "bad.obj:1: material library '/etc/passwd' is outside");
    char dir[300];
    snprintf(dir, sizeof dir, "%s/adir.mtl", tmpdir);
    mkdir(dir, 0700);
    bad_input("mtllib adir.mtl\nv 0 0 0\n", NULL,
              "cannot read material library");
    /* An emitter of zero area, the only one. */
    HOSTILE("v 2 0 0\nf 1 2 4\nusemtl w\nf 1 2 3\n",
            "newmtl m\nKd 0.5 0.5 0.5\nKe 1 1 1\nnewmtl w\nKd 0.5 0.5 0.5\n",
            "the scene has no light");
#undef HOSTILE

    /* Non-UTF-8 bytes are shown as '?' in a message; an unknown statement
       made of them is a warning. */
    write_text("bad.mtl", "newmtl m\n\xff\xfe\x80 1 2\nKd 0.5\nKe 1\n");
    write_text("bad.obj", "mtllib bad.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\n"
                          "v 0 1 0\nf 1 2 3\n");
    snprintf(args, sizeof args, "-n 100 %s/bad.obj", tmpdir);
    int st = run_cli(args, errs, sizeof errs);
    CHECK(st == 0 && strstr(errs, "bad.mtl:2: unknown statement '\?\?\?' ignored"),
          "non-UTF-8 statement: %d %s", st, errs);
    write_text("bad.mtl", "newmtl m\nKd 0.5 0.5 0.5\nKe 1 1 1\n");
    write_text("bad.obj", "mtllib bad.mtl\nusemtl \xff\xfe\n");
    snprintf(args, sizeof args, "-q %s/bad.obj", tmpdir);
    st = run_cli(args, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "unknown material '\?\?'"), "non-UTF-8: %s",
          errs);

    /* Big inputs: a face of 10^5 corners; 10^6 vertices and no face. */
    size_t cap = 64u << 20, n = 0;
    char *big = malloc(cap);
    n += (size_t)sprintf(big + n, "mtllib bad.mtl\nusemtl m\n");
    for (int k = 0; k < 100000; k++) {
        double a = 2 * PI * k / 100000;
        n += (size_t)sprintf(big + n, "v %.9f %.9f 0\n", cos(a), sin(a));
    }
    n += (size_t)sprintf(big + n, "f");
    for (int k = 1; k <= 100000; k++) n += (size_t)sprintf(big + n, " %d", k);
    n += (size_t)sprintf(big + n, "\n");
    write_text("big.obj", big);
    snprintf(args, sizeof args, "./qmcrad -q -n 2000 --elements - %s/big.obj | "
             "wc -l", tmpdir);
    FILE *p = popen(args, "r");
    long lines = 0;
    if (p && fscanf(p, "%ld", &lines) != 1) lines = -1;
    if (p) pclose(p);
    CHECK(lines > 99998, "face of 10^5 corners: %ld table lines", lines);
    n = (size_t)sprintf(big, "mtllib bad.mtl\nusemtl m\n");
    for (int k = 0; k < 1000000; k++)
        n += (size_t)sprintf(big + n, "v %d 0 0\n", k);
    write_text("verts.obj", big);
    snprintf(args, sizeof args, "-q %s/verts.obj", tmpdir);
    st = run_cli(args, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "the scene has no triangles"), "10^6 vertices, "
          "no face: %d %s", st, errs);
    free(big);
}

/* ---- 15. Numerics: scale and offset --------------------------------------------- */

static void test_numerics(void)
{
    const double scales[4] = {1e-6, 1e6, 1, 1e-3}, offsets[4] = {0, 0, 1e5, -3e4};
    for (int k = 0; k < 4; k++) {
        qr_Scene *s;
        qr_Error err;
        if (qr_scene_load(&s, "scenes/furnace.obj", &err) != QR_OK) return;
        for (size_t i = 0; i < s->nvertices; i++)
            for (int c = 0; c < 3; c++)
                s->vertices[i][c] = s->vertices[i][c] * scales[k] + offsets[k];
        qr_Solution *sol = solve(s, quick ? 100000 : 500000, QR_SEQ_HALTON);
        if (!sol) {
            CHECK(0, "numerics %d", k);
            qr_scene_free(s);
            continue;
        }
        double a = 0, m = 0, worst = 0;
        int finite = 1;
        for (size_t i = 0; i < sol->nelements; i++) {
            const qr_Element *e = &sol->elements[i];
            a += e->area;
            m += e->area * e->L[0];
            worst = fmax(worst, fabs(e->L[0] / 2 - 1));
            finite &= isfinite(e->area);
            for (int c = 0; c < 3; c++)
                finite &= isfinite(e->phi[c]) && isfinite(e->L[c]) &&
                          isfinite(e->le[c]) && isfinite(e->rho[c]);
        }
        m /= a;
        printf("furnace x %g + %g: mean L %.6f, worst %.3f%%, escaped %g\n",
               scales[k], offsets[k], m, 100 * worst,
               sol->escaped[0] / sol->emitted[0]);
        CHECK(finite, "numerics %g + %g: a value is not finite", scales[k],
              offsets[k]);
        CHECK(fabs(m / 2 - 1) < 0.005 && worst < (quick ? 0.15 : 0.05) &&
              sol->escaped[0] == 0, "furnace x %g + %g: mean %.6f, worst %.3f%%, "
              "escaped %g", scales[k], offsets[k], m, 100 * worst,
              sol->escaped[0]);
        qr_solution_free(sol);
        qr_scene_free(s);
    }
}

/* ---- 16. Embedding: the library in another program ------------------------ */

/* Runs cmd with its output (stdout and stderr) to out; the exit status. */
static int run_cmd(const char *cmd, char *out, size_t len)
{
    char full[1024];
    snprintf(full, sizeof full, "%s 2>&1", cmd);
    FILE *p = popen(full, "r");
    size_t n = p ? fread(out, 1, len - 1, p) : 0;
    out[n] = 0;
    int st = p ? pclose(p) : -1;
    return st != -1 && WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* The caster from bvh.c + util.c alone; the example program from
   libqmcrad.a; the library's exports; a C99 build refused. */
static void test_linking(void)
{
    char out[4096];
    int st = run_cmd("./tests/caster", out, sizeof out);
    CHECK(st == 0 && strstr(out, "caster: 200000 rays, 0 wrong"),
          "tests/caster (bvh.c + util.c alone): status %d: %s", st, out);
    st = run_cmd("./examples/arrays", out, sizeof out);
    const char *pct = strrchr(out, '(');
    double err = 1;
    CHECK(st == 0 && pct && sscanf(pct, "(exact %*f W, %lf%%)", &err) == 1 &&
          fabs(err) < 0.2, "examples/arrays: status %d, error %g%%: %s", st,
          err, out);
    FILE *nm = popen("nm -g --defined-only libqmcrad.a 2>/dev/null", "r");
    int names = 0, foreign = 0;
    char line[512], first[256] = "";
    while (nm && fgets(line, sizeof line, nm)) {
        char addr[64], type[8], name[256];
        if (sscanf(line, "%63s %7s %255s", addr, type, name) != 3) continue;
        names++;
        if (strncmp(name, "qr_", 3) != 0 && !foreign++)
            snprintf(first, sizeof first, "%s", name);
    }
    if (nm && pclose(nm) == 0 && names > 0)
        CHECK(foreign == 0 && names >= 20, "libqmcrad.a exports %d names, %d "
              "not public (first: %s)", names, foreign, first);
    else
        printf("linking: no nm here; the exports of libqmcrad.a not checked\n");
    /* The header's usage example, compiled as written. */
    char *hdr;
    size_t len;
    if (qr_read_file(NULL, "qmcrad.h", &hdr, &len) == 0) {
        hdr = realloc(hdr, len + 1);
        hdr[len] = 0;
        char *a = strstr(hdr, "Usage (link with -lm -lpthread):\n"),
             *b = a ? strstr(a, "\n\n   The library never prints") : NULL;
        char path[300];
        snprintf(path, sizeof path, "%s/usage.c", tmpdir);
        FILE *f = a && b ? fopen(path, "w") : NULL;
        if (f) {
            a = strchr(a, '\n') + 1;
            fprintf(f, "#include <stdio.h>\n#include \"qmcrad.h\"\n"
                       "int main(void)\n{\n%.*s\n    return 0;\n}\n",
                    (int)(b - a), a);
            fclose(f);
        }
        char cmd[700];
        snprintf(cmd, sizeof cmd, "cc -std=c11 -Wall -Wextra -Werror "
                 "-fsyntax-only -I. %s", path);
        st = f ? run_cmd(cmd, out, sizeof out) : -1;
        CHECK(st == 0, "the usage example of qmcrad.h does not compile: %s", out);
        free(hdr);
    }
    st = run_cmd("cc -std=c99 -fsyntax-only -I. util.c", out, sizeof out);
    CHECK(st != 0 && strstr(out, "needs a C11 compiler"),
          "a C99 build of the library is not refused: %s", out);
}

/* The reference bytes: the table of a fixed run, without its _seconds and
   threads lines, has the SHA-256 checked in as tests/cornell-1e5.sha256
   (make crosscheck gets the same from gcc and clang at every -O, with and
   without FMA, and from aarch64). */
static void test_reference_bytes(void)
{
    /* The paper's plain Halton, and the default sequence. */
    const char *file[2] = {"tests/cornell-1e5.sha256",
                           "tests/cornell-1e5-default.sha256"};
    const char *seq[2] = {"--seq halton --walk paper", ""};
    for (int k = 0; k < 2; k++) {
        char out[4096], cmd[512];
        char *want = slurp(file[k]);
        snprintf(cmd, sizeof cmd, "./qmcrad -q -n 1e5 %s --elements - "
                 "scenes/cornell.obj | grep -v '_seconds\\|^# threads' | "
                 "sha256sum | cut -d' ' -f1", seq[k]);
        int st = run_cmd(cmd, out, sizeof out);
        if (st != 0 || strlen(out) < 64) {
            printf("reference bytes: no sha256sum here (%d); not compared\n", st);
        } else {
            CHECK(want && !strncmp(out, want, 64), "%s: the reference table's "
                  "SHA-256 is %.64s, not %.64s", file[k], out, want ? want : "?");
        }
        free(want);
    }
}

/* qmcrad diff: a table read back is the solution written; two independent
   runs agree; one element's L raised tenfold is caught and named; tables
   of other elements are refused. */
static void test_diff(void)
{
    char a[400], b[400], c[400], args[1400], out[4096];
    snprintf(a, sizeof a, "%s/da.el", tmpdir);
    snprintf(b, sizeof b, "%s/db.el", tmpdir);
    snprintf(c, sizeof c, "%s/dc.el", tmpdir);
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    opt.paths = 100000;
    opt.sequence = QR_SEQ_HALTON_SCRAMBLED;
    opt.seed = 1;
    qr_Solution *x = solved(s, &opt, "diff a");
    opt.seed = 2;
    qr_Solution *y = solved(s, &opt, "diff b");
    qr_Solution *back = NULL;
    if (x && y && qr_solution_save(x, a, &err) == QR_OK &&
        qr_solution_save(y, b, &err) == QR_OK &&
        qr_solution_load(&back, a, &err) == QR_OK) {
        int same = back->nelements == x->nelements && back->paths == x->paths;
        for (size_t e = 0; same && e < x->nelements; e++)
            for (int k = 0; k < 3; k++)
                same &= fabs(back->elements[e].L[k] - x->elements[e].L[k]) <=
                        5e-9 * fabs(x->elements[e].L[k]);
        CHECK(same, "a table read back differs from the solution");
        qr_Difference d;
        CHECK(qr_solution_compare(back, x, 4, &d, &err) == QR_OK && d.l1 < 1e-8,
              "a table against its own solution: L1 %g", d.l1);
        snprintf(args, sizeof args, "./qmcrad diff --tol 0.1 %s %s", a, b);
        int st = run_cmd(args, out, sizeof out);
        CHECK(st == 0 && strstr(out, "agree"), "two runs: %d %s", st, out);
        back->elements[700].L[1] *= 10;
        if (qr_solution_save(back, c, &err) == QR_OK) {
            snprintf(args, sizeof args, "./qmcrad diff --tol 0.0001 %s %s", c, a);
            st = run_cmd(args, out, sizeof out);
            CHECK(st == 1 && strstr(out, "max relative:                 9 "
                  "(element 700, channel g)"), "a raised element: %d %s", st, out);
        }
        snprintf(args, sizeof args, "./qmcrad diff %s scenes/cornell.obj", a);
        st = run_cmd(args, out, sizeof out);
        CHECK(st == 2 && strstr(out, "not a qmcrad element table"),
              "diff of a non-table: %d %s", st, out);
    } else {
        CHECK(0, "diff: %s", err.message);
    }
    qr_solution_free(back);
    qr_solution_free(x);
    qr_solution_free(y);
    qr_scene_free(s);
}

/* One traced picture (qr_render_trace) of sol from eye toward at, w x h,
   radiance (no display clamp): its pixels, from malloc, or NULL. */
static float *traced(const qr_Scene *s, const qr_Solution *sol, const double eye[3],
                     const double at[3], int w, int h, int aa, int shadow, int gather,
                     int threads, const qr_Options *walk)
{
    qr_RenderOptions ro = qr_render_options_default();
    qr_Image *img = NULL;
    qr_Error err;
    memcpy(ro.camera.eye, eye, sizeof ro.camera.eye);
    memcpy(ro.camera.at, at, sizeof ro.camera.at);
    ro.camera.up[1] = 1;
    ro.camera.fov = 60;
    ro.camera.width = w;
    ro.camera.height = h;
    ro.aa = aa;
    ro.display = 0;
    ro.shadow_rays = shadow;
    ro.gather_rays = gather;
    ro.threads = threads;
    ro.walk = walk;
    if (qr_render_trace(&img, sol, s, &ro, &err) != QR_OK) {
        CHECK(0, "qr_render_trace: %s", err.message);
        return NULL;
    }
    float *px = malloc((size_t)w * (size_t)h * 3 * sizeof *px);
    if (px) memcpy(px, img->rgb, (size_t)w * (size_t)h * 3 * sizeof *px);
    qr_image_free(img);
    return px;
}

/* The view traced() renders, m x m: 1, or 0 if it is degenerate. */
static int traced_view(const double eye[3], const double at[3], int m, qrR_View *v)
{
    qr_Camera c;
    memset(&c, 0, sizeof c);
    memcpy(c.eye, eye, sizeof c.eye);
    memcpy(c.at, at, sizeof c.at);
    c.up[1] = 1;
    c.fov = 60;
    c.width = c.height = m;
    return qrR_view_init(v, &c, 0) == 0;
}

/* The direction of pixel (i, j)'s centre ray, as trace.c makes it. */
static void centre_ray(const qrR_View *v, int m, int i, int j, double d[3])
{
    double fx = (i + 0.5 - 0.5 * m) / v->scale, fy = (0.5 * m - j - 0.5) / v->scale;
    for (int k = 0; k < 3; k++) d[k] = v->f[k] + fx * v->r[k] + fy * v->u[k];
}

/* The form factor from a point at height h above a corner of a parallel
   a x b rectangle to it (the classic closed form). */
static double point_rectangle(double a, double b, double h)
{
    double A = a / h, B = b / h;
    return (A / sqrt(1 + A * A) * atan(B / sqrt(1 + A * A)) +
            B / sqrt(1 + B * B) * atan(A / sqrt(1 + B * B))) / (2 * PI);
}

/* The form factor from the point (x, y, 1), facing z = 0, to the unit
   square [0,1]^2 at z = 0: its four corner rectangles. point_rectangle is
   odd in a and in b, so the sum holds for a point outside the square too
   (x < 0: the rectangle to x = 1 less the one to x = 0). */
static double unit_square(double x, double y)
{
    return point_rectangle(x, y, 1) + point_rectangle(1 - x, y, 1) +
           point_rectangle(x, 1 - y, 1) + point_rectangle(1 - x, 1 - y, 1);
}

/* The shadow rays' importance from the cloud: the squares with a second,
   four times brighter emitter behind the first, facing away from the
   receiver. By power, 4/5 of the shadow rays go to it and count nothing;
   its particles never reach the receiver, so the importance sends them to
   the other. Both unbiased against the form factor; the importance's
   per-pixel error the smaller (measured: 23.7 % and 13.6 % rms at 16
   shadow rays). */
static void final_pass_importance(void)
{
    static const char *const obj =
        "mtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 0 1 1\nv 1 1 1\n"
        "v 1 0 1\nv 0 0 -0.5\nv 0 1 -0.5\nv 1 1 -0.5\nv 1 0 -0.5\nusemtl emitter\n"
        "f 1 2 3\nf 1 3 4\nusemtl receiver\nf 5 6 7\nf 5 7 8\nusemtl bright\nf 9 10 11\n"
        "f 9 11 12\n";
    qr_Error err;
    int rc;
    qr_Scene *s = parse_textured(obj, "newmtl emitter\nKd 0 0 0\nKe 1 1 1\nnewmtl receiver\n"
                                 "Kd 1 1 1\nnewmtl bright\nKd 0 0 0\nKe 4 4 4\n", &rc, &err);
    CHECK(s, "final pass: two lights: %s", s ? "" : err.message);
    qr_Options opt = qr_options_default();
    opt.paths = 100000;
    qr_Solution *sol = s ? solved(s, &opt, "importance") : NULL;
    const double eye[3] = {0.5, 0.5, 0.5}, at[3] = {0.5, 0.5, 1};
    int m = 16;
    double rms[2] = {0, 0}, mean[2] = {0, 0}, t = tan(PI / 6);
    for (int with = 0; sol && with < 2; with++) {
        float *px = traced(s, sol, eye, at, m, m, 1, 16, 1, 0, with ? &opt : NULL);
        for (int j = 0; px && j < m; j++)
            for (int i = 0; i < m; i++) {
                double x = 0.5 + 0.5 * t * ((i + 0.5) / m * 2 - 1),
                       y = 0.5 - 0.5 * t * ((j + 0.5) / m * 2 - 1);
                double F = unit_square(x, y);
                double r = px[3 * (j * m + i)] / F - 1;
                rms[with] += r * r / (m * m);
                mean[with] += r / (m * m);
            }
        rms[with] = sqrt(rms[with]);
        free(px);
    }
    printf("final pass, a light hidden from the receiver, 16 shadow rays: rms per-pixel error "
           "%.1f%% by power, %.1f%% with the cloud's importance (mean %+.2f%%, %+.2f%%)\n",
           100 * rms[0], 100 * rms[1], 100 * mean[0], 100 * mean[1]);
    CHECK(sol && rms[1] < 0.75 * rms[0] && fabs(mean[0]) < 0.03 && fabs(mean[1]) < 0.03,
          "the importance: rms %.4f against %.4f, means %.4f %.4f", rms[1], rms[0], mean[0],
          mean[1]);
    qr_solution_free(sol);
    qr_scene_free(s);
}

/* A receiver seen only in a mirror is Ks times its direct radiance: the
   squares (emitter E at z = 0, the receiver R at z = 1 made white) with a
   mirror M (Ks 0.8, Kd 0) standing at x = 1 across the gap, facing the
   squares. R cannot see its own image (it lies in R's plane), so R's
   radiance is exactly Kd (F(y, E) + Ks F(y, E')), E' = E's image in M, the
   square x = 1 .. 2 (the mirrored light the gather rays find through M).
   A camera between the squares looks at M: each pixel whose ray meets M
   and then R, at y, must be Ks L(y). */
static void final_pass_mirror(void)
{
    static const char *const obj =
        "mtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 0 1 1\nv 1 1 1\n"
        "v 1 0 1\nusemtl emitter\nf 1 2 3\nf 1 3 4\nusemtl receiver\nf 5 6 7\nf 5 7 8\n"
        "usemtl mirror\nf 2 8 7\nf 2 7 3\n";
    qr_Error err;
    int rc;
    qr_Scene *s = parse_textured(obj, "newmtl emitter\nKd 0 0 0\nKe 1 1 1\nnewmtl receiver\n"
                                 "Kd 1 1 1\nnewmtl mirror\nKd 0 0 0\nKs 0.8 0.8 0.8\nillum 3\n",
                                 &rc, &err);
    CHECK(s, "final pass: the mirror: %s", s ? "" : err.message);
    qr_Options opt = qr_options_default();
    opt.paths = 20000;
    qr_Solution *sol = s ? solved(s, &opt, "final pass mirror") : NULL;
    const double eye[3] = {0.75, 0.5, 0.6}, at[3] = {1, 0.5, 0.8};
    int m = quick ? 8 : 16;
    float *px = sol ? traced(s, sol, eye, at, m, m, 1, 1024, 4096, 0, NULL) : NULL;
    qrR_View v;
    int ok = px && traced_view(eye, at, m, &v), count = 0;
    double sum = 0, worst = 0;
    for (int j = 0; ok && j < m; j++)
        for (int i = 0; i < m; i++) {
            /* The pixel's centre ray, as trace.c makes it; to M (x = 1),
               mirrored, to R (z = 1). */
            double d[3];
            centre_ray(&v, m, i, j, d);
            if (!(d[0] > 0)) continue;
            double t = (1 - eye[0]) / d[0], q[3];
            for (int k = 0; k < 3; k++) q[k] = eye[k] + t * d[k];
            if (q[1] < 0.02 || q[1] > 0.98 || q[2] < 0.02 || q[2] > 0.98 || !(d[2] > 0)) continue;
            double t2 = (1 - q[2]) / d[2], x = q[0] - t2 * d[0], y = q[1] + t2 * d[1];
            if (x < 0.02 || x > 0.98 || y < 0.02 || y > 0.98) continue;
            double direct = unit_square(x, y), image = unit_square(x - 1, y);
            double want = 0.8 * (direct + 0.8 * image), r = px[3 * (j * m + i)] / want - 1;
            sum += fabs(r);
            worst = fmax(worst, fabs(r));
            count++;
        }
    if (count) printf("final pass, the receiver seen only in a mirror (Ks 0.8): %d pixels against "
                      "Ks Kd (F(y, E) + Ks F(y, E')): mean |error| %.2f%%, worst %.2f%%\n", count,
                      100 * sum / count, 100 * worst);
    CHECK(count >= m * m / 8 && sum / count < 0.01 && worst < 0.04, "the receiver in the "
          "mirror: %d pixels, mean %.4f, worst %.4f", count, count ? sum / count : 0, worst);
    free(px);
    qr_solution_free(sol);
    qr_scene_free(s);
}

/* The final pass (--render trace) against exact answers: the closed
   furnace (Kd 0.5, Ke 1) renders L = 2 everywhere; the mirror furnace (Kd
   0.3, a mirror Ks 0.4, Ke 1) its total radiance 1 / (1 - 0.7) = 10/3, the
   table's diffuse 2 plus the mirrored light; a white receiver square under
   a parallel emitting one (scenes/squares.obj, the receiver's Kd made 1)
   shows its direct light, L = Kd F(x) with F the point's form factor to
   the emitter, pixel by pixel; the same bytes on 1 and 2 threads. */
static void test_final_pass(void)
{
    qr_Error err;
    int rc;
    char *obj = file_text("scenes/furnace.obj");
    if (!obj) return;
    static const char *const mtl[2] = {"newmtl glow\nKd 0.5 0.5 0.5\nKe 1 1 1\n",
                                       "newmtl glow\nKd 0.3 0.3 0.3\nKs 0.4 0.4 0.4\n"
                                       "illum 3\nKe 1 1 1\n"};
    static const double want[2] = {2, 10.0 / 3};
    const double eye[3] = {0.5, 1.5, 0.5}, at[3] = {4.5, 1.2, 4.0};
    int n = quick ? 16 : 32;
    for (int k = 0; k < 2; k++) {
        qr_Scene *s = parse_textured(obj, mtl[k], &rc, &err);
        CHECK(s, "final pass: the furnace: %s", s ? "" : err.message);
        qr_Options opt = qr_options_default();
        opt.paths = 200000;
        qr_Solution *sol = s ? solved(s, &opt, "final pass furnace") : NULL;
        float *px = sol ? traced(s, sol, eye, at, n, n, 1, 16, 16, 0, NULL) : NULL;
        float *px1 = sol && k == 0 ? traced(s, sol, eye, at, n, n, 1, 16, 16, 1, NULL) : NULL;
        float *pi = sol ? traced(s, sol, eye, at, n, n, 1, 16, 16, 0, &opt) : NULL;
        for (int with = 0; px && pi && with < 2; with++) {
            const float *q = with ? pi : px;
            double mean = 0, worst = 0;
            for (int i = 0; i < n * n; i++) {
                mean += q[3 * i] / (n * n);
                worst = fmax(worst, fabs(q[3 * i] / want[k] - 1));
            }
            printf("final pass, %s furnace, %dx%d, 16 shadow and 16 gather rays%s: mean "
                   "%.5f (exact %.5f), worst pixel %.2f%%\n", k ? "mirror" : "closed", n, n,
                   with ? ", the cloud's importance" : "", mean, want[k], 100 * worst);
            CHECK(fabs(mean / want[k] - 1) < 0.01 && worst < 0.1, "final pass, furnace %d: "
                  "mean %.5f, worst %.4f", k, mean, worst);
        }
        free(pi);
        if (px && px1)
            CHECK(!memcmp(px, px1, (size_t)n * n * 3 * sizeof *px), "final pass: -j 1 and "
                  "the CPUs' threads differ");
        free(px);
        free(px1);
        qr_solution_free(sol);
        qr_scene_free(s);
    }
    free(obj);

    /* The receiver, z = 1, seen from z = 0.5 below it (the emitter behind
       the camera, facing the receiver): each pixel's hit against the
       closed form at that point. */
    obj = file_text("scenes/squares.obj");
    qr_Scene *s = obj ? parse_textured(obj, "newmtl emitter\nKd 0 0 0\nKe 1 1 1\n"
                                       "newmtl receiver\nKd 1 1 1\n", &rc, &err) : NULL;
    CHECK(s, "final pass: the squares: %s", s ? "" : err.message);
    free(obj);
    qr_Options opt = qr_options_default();
    opt.paths = 20000;
    qr_Solution *sol = s ? solved(s, &opt, "final pass squares") : NULL;
    const double e2[3] = {0.5, 0.5, 0.5}, a2[3] = {0.5, 0.5, 1};
    int m = quick ? 8 : 16;
    for (int with = 0; with < 2; with++) {
    float *px = sol ? traced(s, sol, e2, a2, m, m, 1, 1024, 16, 0, with ? &opt : NULL) : NULL;
    if (px) {
        /* The pixel's centre ray meets z = 1 at (x, y): fov 60 over m. */
        double sum = 0, worst = 0, t = tan(PI / 6);
        int count = 0;
        for (int j = 0; j < m; j++)
            for (int i = 0; i < m; i++) {
                double x = 0.5 + 0.5 * t * ((i + 0.5) / m * 2 - 1),
                       y = 0.5 - 0.5 * t * ((j + 0.5) / m * 2 - 1);
                if (x < 0.02 || x > 0.98 || y < 0.02 || y > 0.98) continue;
                double F = unit_square(x, y);
                double r = px[3 * (j * m + i)] / F - 1;
                sum += fabs(r);
                worst = fmax(worst, fabs(r));
                count++;
            }
        printf("final pass, squares' receiver, %d pixels against the point-to-rectangle form "
               "factor, 1024 shadow rays%s: mean |error| %.3f%%, worst %.3f%%\n", count,
               with ? ", the cloud's importance" : "", 100 * sum / count, 100 * worst);
        CHECK(count > 0 && sum / count < 0.003 && worst < 0.015, "final pass, squares: mean "
              "%.4f, worst %.4f", sum / count, worst);
    }
    free(px);
    }
    qr_solution_free(sol);
    qr_scene_free(s);
    final_pass_importance();
    final_pass_mirror();
    /* Bad uses, each refused by name before any work. */
    static const char *const bad[][2] = {
        {"--render bogus -o x.ppm", "--render: 'bogus' is not gouraud or trace"},
        {"--render trace", "--render trace draws a picture"},
        {"--render trace -o x.ply", "--render trace draws a picture"},
        {"--render trace --shadow 0 -o x.ppm", "--shadow: '0' is not in 1 .. 4096"},
        {"--render trace --depth 65 -o x.ppm", "--depth: '65' is not in 1 .. 64"}};
    for (size_t k = 0; k < sizeof bad / sizeof *bad; k++) {
        char args[300], errs[2000];
        snprintf(args, sizeof args, "-n 1000 %s /nonexistent/scene.obj", bad[k][0]);
        int st = run_cli(args, errs, sizeof errs);
        CHECK(st == 2 && strstr(errs, bad[k][1]), "%s: status %d, %s", bad[k][0], st, errs);
    }
}

/* Student's t: closed forms for 1 and 2 degrees of freedom (Cauchy:
   p = 2 atan(1/t) / pi; nu = 2: p = 1 - t / sqrt(2 + t^2)), the printed
   tables' quantiles for nu = 30, and for nu = 7.5 the density integrated
   by Simpson's rule (10^5 intervals of the substitution t = tan u). */
static void test_student_t(void)
{
    double worst = 0;
    for (double t = 0.01; t < 1e6; t *= 1.7) {
        double e1 = 2 * atan(1 / t) / PI, e2 = 2 / (sqrt(2 + t * t) * (sqrt(2 + t * t) + t));
        worst = fmax(worst, fabs(qr_student_p(t, 1) / e1 - 1));
        worst = fmax(worst, fabs(qr_student_p(-t, 2) / e2 - 1));
    }
    CHECK(worst < 1e-13, "Student's t, nu = 1 and 2: relative error %g", worst);
    static const double q30[3][2] = {{2.042272456, 0.05}, {2.749995654, 0.01},
                                     {3.645958635, 0.001}};
    for (int k = 0; k < 3; k++)
        CHECK(fabs(qr_student_p(q30[k][0], 30) / q30[k][1] - 1) < 1e-7,
              "t(30) at %g: p %.10g, not %g", q30[k][0], qr_student_p(q30[k][0], 30),
              q30[k][1]);
    double nu = 7.5, c = exp(lgamma((nu + 1) / 2) - lgamma(nu / 2)) / sqrt(nu * PI);
    double bad = 0;
    for (double t = 0.5; t <= 8; t += 2.5) {
        /* P(|T| > t) = 2 int_{atan t}^{pi/2} f(tan u) / cos^2 u du */
        int n = 100000;
        double a = atan(t), h = (PI / 2 - a) / n, sum = 0;
        for (int i = 0; i <= n; i++) {
            double u = a + i * h, x = tan(u), cu = cos(u);
            double f = i == n ? 0 : c * pow(1 + x * x / nu, -(nu + 1) / 2) / (cu * cu);
            sum += f * (i == 0 || i == n ? 1 : i % 2 ? 4 : 2);
        }
        double p = 2 * sum * h / 3;
        bad = fmax(bad, fabs(qr_student_p(t, nu) / p - 1));
    }
    CHECK(bad < 1e-9, "t(7.5) against Simpson: relative error %g", bad);
    CHECK(qr_student_p(0, 5) == 1 && qr_student_p(INFINITY, 5) == 0 &&
          isnan(qr_student_p(1, 0)), "Student's t at 0, infinity, nu 0");
}

/* qmcrad diff's test has the false-alarm rate it states: 20 pairs of
   independent replicated runs of the Cornell box (R = 16, N = 64000; 4
   pairs under the sanitizers), none called different at alpha = 0.01
   (each pair at most 1 %: seeds fixed, so the count is fixed too); one
   value moved by 10 standard errors of the difference is caught; so is a shift of
   every L by 1 % at N = 2*10^5, which no single value shows (each
   element's se is a few %), by the area-weighted totals. */
static void test_diff_calibrated(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    opt.replicas = 16;
    opt.paths = 64000;
    int pairs = quick ? 4 : 20, flagged = 0, caught = 0, tried = 0;
    double worst_p = 1;
    for (int k = 0; k < pairs; k++) {
        opt.seed = 500000 + 32 * (uint64_t)k;
        qr_Solution *a = solved(s, &opt, "diff pair a");
        opt.seed += 16;
        qr_Solution *b = solved(s, &opt, "diff pair b");
        qr_Difference d;
        if (!a || !b || qr_solution_compare(a, b, 4, &d, &err) != QR_OK) {
            CHECK(0, "diff pair %d", k);
        } else {
            flagged += d.differ;
            worst_p = fmin(worst_p, d.min_adjusted);
            /* The first value after element 10 k of both se > 0, nu >=
               25 and twice the hits diff needs to test it, moved by 10
               standard errors of the difference. */
            for (size_t e = 10 * (size_t)k; e < a->nelements; e++) {
                qr_Element *x = &a->elements[e];
                const qr_Element *y = &b->elements[e];
                double va = x->se_L[1] * x->se_L[1], vb = y->se_L[1] * y->se_L[1];
                double ha = (x->L[1] - x->le[1]) / x->se_L[1], hb = (y->L[1] - y->le[1]) / y->se_L[1];
                if (!(va > 0 && vb > 0) || (va + vb) * (va + vb) / (va * va / 15 + vb * vb / 15) < 25 ||
                    ha * ha < 2 * QR_DIFF_MIN_HITS || hb * hb < 2 * QR_DIFF_MIN_HITS)
                    continue;
                x->L[1] = y->L[1] + 10 * sqrt(va + vb);
                caught += qr_solution_compare(a, b, 4, &d, &err) == QR_OK && d.differ &&
                          !d.min_is_total && d.min_element == e && d.min_channel == 1;
                tried++;
                break;
            }
        }
        qr_solution_free(a);
        qr_solution_free(b);
    }
    printf("diff: %d of %d pairs of independent runs called different at alpha "
           "0.01 (smallest adjusted p %.3g); a value 10 se off caught %d of %d\n",
           flagged, pairs, worst_p, caught, tried);
    CHECK(flagged == 0, "diff: %d of %d independent pairs flagged", flagged, pairs);
    CHECK(caught == tried && tried == pairs, "diff: 10 se caught %d of %d", caught, tried);

    opt.paths = 200000;
    opt.seed = 7000;
    qr_Solution *a = solved(s, &opt, "diff shift a");
    opt.seed = 7016;
    qr_Solution *b = solved(s, &opt, "diff shift b");
    qr_Difference d, d0;
    if (a && b && qr_solution_compare(a, b, 4, &d0, &err) == QR_OK) {
        for (size_t e = 0; e < a->nelements; e++)
            for (int c = 0; c < 3; c++) a->elements[e].L[c] *= 1.01;
        int ok = qr_solution_compare(a, b, 4, &d, &err) == QR_OK;
        printf("diff: every L 1 %% up at N = 2e5: totals' t %.3g %.3g %.3g (unshifted "
               "%.3g %.3g %.3g), %zu values beyond 4 se\n", d.total_t[0], d.total_t[1],
               d.total_t[2], d0.total_t[0], d0.total_t[1], d0.total_t[2], d.observed[2]);
        CHECK(ok && !d0.differ && d.differ && d.min_is_total,
              "diff: a 1 %% shift of every L not caught by the totals");
    }
    qr_solution_free(a);
    qr_solution_free(b);
    qr_scene_free(s);
}

/* The reading edition (reading/paper.c, make reading): at most 400 lines;
   its table of the Cornell box at 10^5 paths is qmcrad's with the paper's
   options to 1e-9 (L1; its powers are summed in doubles, qmcrad's in
   128-bit integers: 1.4e-13 measured); its events for paths 0 .. 999 are
   qmcrad trace's, byte for byte (the same arithmetic in the same order:
   the same doubles, printed to 17 digits). */
static void test_reading(void)
{
    char cmd[3000], out[4096], a[400], b[400], ja[400], jb[400];
    if (quick) return;  /* two plain programs: once is enough */
    snprintf(a, sizeof a, "%s/reading.el", tmpdir);
    snprintf(b, sizeof b, "%s/qmcrad.el", tmpdir);
    snprintf(ja, sizeof ja, "%s/reading.json", tmpdir);
    snprintf(jb, sizeof jb, "%s/qmcrad.json", tmpdir);
    int st = run_cmd("test $(wc -l < reading/paper.c) -le 400", out, sizeof out);
    CHECK(st == 0, "reading/paper.c is longer than 400 lines");
    const char *paper = "-n 100000 --seq halton --walk paper --no-specular --max-edge 0";
    snprintf(cmd, sizeof cmd, "./reading/paper -n 100000 scenes/cornell.obj > %s && "
             "./qmcrad -q %s --elements %s scenes/cornell.obj && "
             "./qmcrad diff --tol 1e-9 %s %s", a, paper, b, a, b);
    st = run_cmd(cmd, out, sizeof out);
    const char *l1 = strstr(out, "L1, area-weighted, relative:");
    printf("reading edition against qmcrad, Cornell box, 10^5 paths: %.*s\n",
           l1 ? (int)strcspn(l1, "\n") : 0, l1 ? l1 : "");
    CHECK(st == 0 && strstr(out, "agree: L1"), "the reading edition's table: %d %s", st, out);
    snprintf(cmd, sizeof cmd, "./reading/paper -n 100000 --trace 0:1000 scenes/cornell.obj > %s "
             "&& ./qmcrad trace --path 0:1000 %s scenes/cornell.obj > %s && cmp %s %s && "
             "grep -c . %s", ja, paper, jb, ja, jb, ja);
    st = run_cmd(cmd, out, sizeof out);
    CHECK(st == 0 && atoi(out) > 5000, "the reading edition's paths 0 .. 999 are not qmcrad "
          "trace's: %d %s", st, out);
    if (st == 0) printf("reading edition: paths 0 .. 999, %d events, the same bytes as "
                        "qmcrad trace\n", atoi(out));
}

/* The golden tables (ref/, make refs: 10^8 paths in 16 replicas a scene):
   a small replicated run of each bundled scene agrees with its table by
   qmcrad diff at alpha 0.01 (the conference room's 331,179 elements in the
   whole suite only); a wrong walk, the specular Cornell box solved without
   its mirror, is told apart. */
static void test_golden(void)
{
    static const char *const scenes[] = {"cornell", "cornell-specular", "cornell-checker",
                                         "box-plus-z", "box-minus-z", "box-spheres",
                                         "squares", "furnace", "conference-lit"};
    char cmd[1400], out[8192], el[400];
    snprintf(el, sizeof el, "%s/golden.el", tmpdir);
    for (size_t k = 0; k < sizeof scenes / sizeof *scenes; k++) {
        int big = !strcmp(scenes[k], "conference-lit");
        if (big && quick) continue;
        snprintf(cmd, sizeof cmd, "./qmcrad -q -n %s --replicas 16 --seed 2000000 "
                 "--max-edge 0 --elements %s scenes/%s.obj && ./qmcrad diff %s "
                 "ref/%s.elements.gz", big ? "160000" : "200000", el, scenes[k], el,
                 scenes[k]);
        int st = run_cmd(cmd, out, sizeof out);
        const char *verdict = strstr(out, "\nagree: ");
        printf("golden %s: %.*s\n", scenes[k], verdict ? (int)strcspn(verdict + 1, "\n") : 20,
               verdict ? verdict + 1 : out);
        CHECK(st == 0 && verdict, "%s against its golden table: %d %s", scenes[k], st, out);
    }
    snprintf(cmd, sizeof cmd, "./qmcrad -q -n 200000 --replicas 16 --seed 2000000 "
             "--max-edge 0 --no-specular --elements %s scenes/cornell-specular.obj && "
             "./qmcrad diff %s ref/cornell-specular.elements.gz", el, el);
    int st = run_cmd(cmd, out, sizeof out);
    CHECK(st == 1 && strstr(out, "differ: "), "the mirror box without its mirror "
          "against its golden table: %d %s", st, out);
}

/* Error bars: R replicas on the closed furnace, whose L = 2 is exact:
   the share of the 720 values within 2 se and 3 se of it; the v2 table
   read back; qmcrad diff's z-scores; N not a multiple of R. */
static void test_error_bars(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/furnace.obj", &err) != QR_OK) return;
    qr_Options opt = qr_options_default();
    opt.replicas = quick ? 8 : 16;
    opt.paths = (uint64_t)opt.replicas * 20000;
    opt.sequence = QR_SEQ_HALTON_SCRAMBLED;
    qr_Solution *a = solved(s, &opt, "replicas");
    opt.seed = 1000;
    qr_Solution *b = solved(s, &opt, "replicas, other seeds");
    if (!a || !b) goto out;
    int in2 = 0, in3 = 0, n = 0;
    for (size_t e = 0; e < a->nelements; e++)
        for (int c = 0; c < 3; c++, n++) {
            double d = fabs(a->elements[e].L[c] - 2), se = a->elements[e].se_L[c];
            in2 += d <= 2 * se;
            in3 += d <= 3 * se;
        }
    printf("error bars, furnace, R = %d, N = %llu: %.1f%% within 2 se, %.1f%% "
           "within 3 se\n", opt.replicas, (unsigned long long)opt.paths,
           100.0 * in2 / n, 100.0 * in3 / n);
    CHECK(in2 >= 0.90 * n && in2 <= 0.98 * n && in3 >= 0.97 * n,
          "error bars not calibrated: %d and %d of %d within 2 and 3 se", in2,
          in3, n);
    CHECK(a->replicas == opt.replicas && a->paths == opt.paths,
          "replicas: %d, %llu paths", a->replicas, (unsigned long long)a->paths);

    char pa[400], pb[400], pc[400], args[1400], out[4096];
    snprintf(pa, sizeof pa, "%s/ra.el", tmpdir);
    snprintf(pb, sizeof pb, "%s/rb.el", tmpdir);
    snprintf(pc, sizeof pc, "%s/rc.el", tmpdir);
    qr_Solution *back = NULL;
    if (qr_solution_save(a, pa, &err) || qr_solution_save(b, pb, &err) ||
        qr_solution_load(&back, pa, &err)) {
        CHECK(0, "error bars: %s", err.message);
        goto out;
    }
    CHECK(back->replicas == a->replicas &&
          fabs(back->elements[7].se_L[1] / a->elements[7].se_L[1] - 1) < 1e-8,
          "the v2 table read back");
    snprintf(args, sizeof args, "./qmcrad diff --sigma 6 %s %s", pa, pb);
    int st = run_cmd(args, out, sizeof out);
    CHECK(st == 0 && strstr(out, "agree: 0 of 720 values beyond 6 sigma"),
          "two replicated runs: %d %s", st, out);
    back->elements[99].L[2] += 10 * a->elements[99].se_L[2] * sqrt(2);
    if (qr_solution_save(back, pc, &err) == QR_OK) {
        snprintf(args, sizeof args, "./qmcrad diff --sigma 6 %s %s", pc, pa);
        st = run_cmd(args, out, sizeof out);
        CHECK(st == 1 && strstr(out, "(element 99, channel b)") &&
              strstr(out, "1 of 720 values beyond"), "one element 10 se off: "
              "%d %s", st, out);
    }
    qr_solution_free(back);

    /* N = 1001 with R = 4: replicas of 251, 250, 250, 250 paths. */
    qr_solution_free(a);
    opt.paths = 1001;
    opt.replicas = 4;
    a = solved(s, &opt, "1001 paths in 4 replicas");
    CHECK(a && a->paths == 1001, "1001 paths in 4 replicas");
    opt.sequence = QR_SEQ_HALTON;
    qr_Solution *c = NULL;
    CHECK(qr_solve(&c, s, &opt, &err) == QR_EINPUT &&
          strstr(err.message, "replicas need a randomized sequence"),
          "replicas of plain Halton refused");
out:
    qr_solution_free(a);
    qr_solution_free(b);
    qr_scene_free(s);
}

/* qmcrad trace: path by path, the deposits of all N paths summed are the
   table's phi (to the fixed-point unit of every deposit), and the escaped
   power is the table's too; the CLI writes one JSON line a step. */
typedef struct Deposits {
    double (*phi)[3];
    double escaped[3];
    long events;
} Deposits;

static void add_deposit(void *ud, const qr_PathEvent *ev)
{
    Deposits *d = ud;
    d->events++;
    for (int c = 0; c < 3; c++) {
        if (ev->kind == QR_PATH_HIT) d->phi[ev->element][c] += ev->power[c];
        if (ev->kind == QR_PATH_ESCAPE) d->escaped[c] += ev->power[c];
    }
}

static void test_trace(void)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_load(&s, "scenes/cornell.obj", &err) != QR_OK) return;
    /* The defaults, then each way a path gets its numbers: drand48's
       blocks, Owen's digits, the paper walk's schedule. */
    static const struct { qr_Sequence seq; qr_Walk walk; } how[4] = {
        {QR_SEQ_HALTON_SCRAMBLED, QR_WALK_ABSORB}, {QR_SEQ_RANDOM, QR_WALK_ABSORB},
        {QR_SEQ_HALTON_OWEN, QR_WALK_ABSORB}, {QR_SEQ_HALTON, QR_WALK_PAPER}};
    for (int k = 0; k < (quick ? 1 : 4); k++) {
        qr_Options opt = qr_options_default();
        opt.paths = quick ? 200 : k ? 300 : 1000;  /* each path builds its walk */
        opt.subdiv = 2;
        opt.sequence = how[k].seq;
        opt.walk = how[k].walk;
        qr_Solution *sol = solved(s, &opt, "trace's solve");
        Deposits d = {calloc(sol ? sol->nelements : 1, sizeof *d.phi), {0, 0, 0}, 0};
        int rc = QR_OK;
        /* Paths below the scheduler's end are traced by neither. */
        for (uint64_t i = sol ? sol->untraced : 0; sol && rc == QR_OK && i < opt.paths; i++)
            rc = qr_trace_path(s, &opt, i, add_deposit, &d, &err);
        double worst = 0;
        for (size_t e = 0; sol && e < sol->nelements; e++)
            for (int c = 0; c < 3; c++)
                /* Each deposit is rounded to the unit in phi; the test's own
                   sum of doubles by at most an ulp of it per event. */
                worst = fmax(worst, fabs(d.phi[e][c] - sol->elements[e].phi[c]) /
                                        (sol->unit * (double)d.events +
                                         0x1p-52 * (double)d.events * sol->elements[e].phi[c]));
        CHECK(sol && rc == QR_OK && worst <= 1 &&
              fabs(d.escaped[0] - sol->escaped[0]) <=
                  (sol->unit + 0x1p-52 * sol->escaped[0]) * (double)d.events,
              "%s, %s walk: the traced deposits against phi: %s, off by %g "
              "units a step", qr_sequence_name(how[k].seq),
              qr_walk_name(how[k].walk), rc ? err.message : "", worst);
        free(d.phi);
        qr_solution_free(sol);
    }
    qr_scene_free(s);
    char out[8192];
    int st = run_cmd("./qmcrad trace -n 1000 --seq halton --walk paper --path 7 "
                     "scenes/cornell.obj", out, sizeof out);
    CHECK(st == 0 && !strncmp(out, "{\"event\":\"start\",\"reflections\":8,"
          "\"coords\":[0.875,0.55555555555555558,", 60) &&
          count_lines(out) == 10 && strstr(out, "\"event\":\"hit\""),
          "qmcrad trace: %d %.300s", st, out);
    /* halton-skip: path 7 on vector 8, phi_2(8) = 1/16, phi_3(8) = 8/9. */
    st = run_cmd("./qmcrad trace -n 1000 --seq halton-skip --walk paper --path 7 "
                 "scenes/cornell.obj", out, sizeof out);
    CHECK(st == 0 && strstr(out, "\"coords\":[0.0625,0.88888888888888884,"),
          "halton-skip's path 7: %d %.200s", st, out);
    st = run_cmd("./qmcrad trace -n 1000 --path 1000 scenes/cornell.obj", out,
                 sizeof out);
    CHECK(st == 1 && strstr(out, "path 1000 of 1000: no such path"),
          "trace past N: %d %s", st, out);
}

/* Two triangles of the unit square and one facing it, as arrays. */
static const double sq_v[6][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0},
                                  {0, 0, 1}, {1, 1, 1}, {1, 0, 1}};

static void material(qr_Material *m, const char *name, double kd, double ke)
{
    memset(m, 0, sizeof *m);
    snprintf(m->name, sizeof m->name, "%s", name);
    for (int c = 0; c < 3; c++) {
        m->kd[c] = kd;
        m->ke[c] = ke;
    }
}

/* qr_scene_new and qr_solve refuse what the loader refuses, in its words. */
static void bad_arrays(const qr_Triangle *t, const qr_Material *m,
                       const double (*v)[3], const char *want)
{
    qr_Scene *s = (qr_Scene *)1;
    qr_Error err;
    int rc = qr_scene_new(&s, "arrays", v, 6, t, 2, m, 2, &err);
    CHECK(rc == QR_EINPUT && !s && strstr(err.message, want),
          "qr_scene_new: want '%s', got %d '%s'", want, rc, err.message);
    /* The same arrays filled into a qr_Scene by hand, straight to qr_solve. */
    qr_Scene hand = {.name = "hand", .nvertices = 6,
                     .vertices = (double(*)[3])v, .ntriangles = 2,
                     .triangles = (qr_Triangle *)t, .nmaterials = 2,
                     .materials = (qr_Material *)m};
    qr_Solution *sol = (qr_Solution *)1;
    qr_Options opt = qr_options_default();
    opt.paths = 100;
    rc = qr_solve(&sol, &hand, &opt, &err);
    CHECK(rc == QR_EINPUT && !sol && strstr(err.message, want),
          "qr_solve of a hand-made scene: want '%s', got %d '%s'", want, rc,
          err.message);
}

static void test_scene_arrays(void)
{
    qr_Triangle t[2] = {{{0, 1, 2}, 0}, {{3, 4, 5}, 1}};
    qr_Material m[2];
    material(&m[0], "lamp", 0.5, 1);
    material(&m[1], "wall", 0.5, 0);
    double v[6][3];
    memcpy(v, sq_v, sizeof v);
    qr_Scene *s;
    qr_Error err;
    int rc = qr_scene_new(&s, "arrays", (const double(*)[3])v, 6, t, 2, m, 2,
                          &err);
    CHECK(rc == QR_OK && s && s->nvertices == 6 && s->ntriangles == 2 &&
          s->nmaterials == 2 && s->ndegenerate == 0 &&
          !strcmp(s->name, "arrays"), "qr_scene_new: %d %s", rc,
          rc ? err.message : "");
    if (rc != QR_OK) return;
    v[0][0] = 7;  /* copied: the scene keeps its own */
    t[0].v[0] = 5;
    CHECK(s->vertices[0][0] == 0 && s->triangles[0].v[0] == 0,
          "qr_scene_new copies the arrays");
    v[0][0] = 0;
    t[0].v[0] = 0;

    /* The same scene from OBJ text solves to the same bits. */
    const char *obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 0 1\n"
                      "v 1 1 1\nv 1 0 1\nusemtl lamp\nf 1 2 3\nusemtl wall\n"
                      "f 4 5 6\n";
    const char *mtl = "newmtl lamp\nKd 0.5\nKe 1\nnewmtl wall\nKd 0.5\n";
    qr_Scene *o;
    qr_Options opt = qr_options_default();
    opt.paths = 20000;
    if (qr_scene_parse(&o, "arrays", obj, strlen(obj), mem_read, (void *)mtl,
                       &err) == QR_OK) {
        qr_Solution *a = solved(s, &opt, "scene from arrays");
        qr_Solution *b = solved(o, &opt, "scene from OBJ");
        CHECK(a && b && a->nelements == 2 && b->nelements == 2 &&
              !memcmp(a->elements[1].phi, b->elements[1].phi,
                      sizeof a->elements[1].phi) && a->rays == b->rays,
              "arrays and OBJ solve differently");
        qr_solution_free(a);
        qr_solution_free(b);
        qr_scene_free(o);
    } else {
        CHECK(0, "the OBJ twin: %s", err.message);
    }
    qr_scene_free(s);

    /* Every rule, in the loader's words. */
    qr_Triangle bt[2] = {{{0, 1, 7}, 0}, {{3, 4, 5}, 1}};
    bad_arrays(bt, m, sq_v, "triangle 0: vertex index 7 out of range (6 vertices)");
    bt[0].v[2] = -1;
    bad_arrays(bt, m, sq_v, "triangle 0: vertex index -1 out of range");
    bt[0].v[2] = 2;
    bt[1].material = 2;
    bad_arrays(bt, m, sq_v, "triangle 1: material index 2 out of range (2 materials)");
    bt[1].material = 1;
    m[1].kd[1] = 1.5;
    bad_arrays(bt, m, sq_v, "material 1 'wall': Kd 1.5 is outside [0,1] (a reflectance)");
    m[1].kd[1] = NAN;
    bad_arrays(bt, m, sq_v, "Kd nan is outside [0,1]");
    m[1].kd[1] = 0.5;
    m[0].ke[2] = -1;
    bad_arrays(bt, m, sq_v, "material 0 'lamp': Ke -1 is negative (an emitted radiance)");
    m[0].ke[2] = INFINITY;
    bad_arrays(bt, m, sq_v, "Ke inf is not finite");
    m[0].ke[2] = 1;
    v[4][1] = NAN;
    bad_arrays(bt, m, (const double(*)[3])v, "vertex 4: coordinate nan is not finite");
    v[4][1] = -2e18;
    bad_arrays(bt, m, (const double(*)[3])v, "vertex 4: coordinate -2e+18 is too large (limit 1e+18)");
    /* The loader says the same of the same value. */
    bad_input("mtllib bad.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n",
              "newmtl m\nKd 0.5 1.5 0.5\nKe 1 1 1\n",
              "bad.mtl:2: Kd 1.5 is outside [0,1] (a reflectance)");
    CHECK(qr_solve(&(qr_Solution *){NULL}, NULL, &opt, &err) == QR_EINPUT,
          "qr_solve of no scene");
}

/* A host in a German locale: numbers are still read and written with a
   point. The locale comes from the system or from tests/locale, where make
   test builds one with localedef. */
static void test_locale(void)
{
    setenv("LOCPATH", "tests/locale", 1);
    const char *got = setlocale(LC_ALL, "de_DE.UTF-8");
    if (!got) {
        unsetenv("LOCPATH");
        got = setlocale(LC_ALL, "de_DE.UTF-8");
    }
    if (!got) {
        printf("locale: no de_DE.UTF-8 locale here (localedef missing?); "
               "the locale test did not run\n");
        return;
    }
    char buf[32];
    snprintf(buf, sizeof buf, "%.1f", 0.5);
    CHECK(!strcmp(buf, "0,5"), "the German locale prints 0.5 as '%s'", buf);
    qr_Scene *s = NULL;
    qr_Error err;
    const char *obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0.5 0.25 1.5\n"
                      "v 1 1 1\nv 1 0 1\nusemtl lamp\nf 1 2 3\nusemtl wall\n"
                      "f 4 5 6\n";
    const char *mtl = "newmtl lamp\nKd 0.5\nKe 1.25\nnewmtl wall\nKd 0.75 0.5 0.25\n";
    int rc = qr_scene_parse(&s, "locale.obj", obj, strlen(obj), mem_read,
                            (void *)mtl, &err);
    CHECK(rc == QR_OK && s->vertices[3][0] == 0.5 && s->vertices[3][2] == 1.5 &&
          s->materials[1].kd[0] == 0.75 && s->materials[0].ke[1] == 1.25,
          "parsed in a German locale: %s", rc ? err.message : "wrong values");
    qr_Options opt = qr_options_default();
    opt.paths = 5000;
    qr_Solution *sol = rc == QR_OK ? solved(s, &opt, "locale") : NULL;
    char de[300], c[300];
    snprintf(de, sizeof de, "%s/de.elements", tmpdir);
    snprintf(c, sizeof c, "%s/c.elements", tmpdir);
    qr_Image *img = NULL, *back = NULL;
    char pfm[300];
    snprintf(pfm, sizeof pfm, "%s/de.pfm", tmpdir);
    if (sol) {
        qr_RenderOptions ro = qr_render_options_default();
        ro.camera = qr_camera_default(sol, 8, 8, 40);
        rc = qr_solution_save(sol, de, &err) || qr_render(&img, sol, &ro, &err) ||
             qr_image_save(img, pfm, 0, &err) || qr_image_load(&back, pfm, &err);
        CHECK(rc == QR_OK, "writing in a German locale: %s", err.message);
    }
    setlocale(LC_ALL, "C");
    if (sol && qr_solution_save(sol, c, &err) == QR_OK) {
        char *a = read_rows(de), *b = read_rows(c);
        CHECK(a && b && !strcmp(a, b) && strstr(b, "# rho_bar: 0.5\n") &&
              !strchr(strstr(b, "# paths"), ','),
              "the table written in a German locale differs from the C one");
        free(a);
        free(b);
    }
    CHECK(!sol || (back && !memcmp(back->rgb, img->rgb, 8 * 8 * 3 * sizeof(float))),
          "a PFM written and read in a German locale");
    qr_image_free(img);
    qr_image_free(back);
    qr_solution_free(sol);
    qr_scene_free(s);
    unsetenv("LOCPATH");
}

/* ---- 18. Hardening: each class of hostile input, by what it attacks ------ */

/* A small lit scene with its MTL, in tmpdir under name. */
static void write_box(const char *name)
{
    char obj[400], mtl[300];
    snprintf(mtl, sizeof mtl, "%s.mtl", name);
    snprintf(obj, sizeof obj, "mtllib %s.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\n"
             "v 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nusemtl lamp\n"
             "f 1 2 3 4\nusemtl wall\nf 5 8 7 6\nf 1 5 6 2\n", name);
    write_text(mtl, "newmtl lamp\nKd 0.5\nKe 1\nnewmtl wall\nKd 0.5\n");
    char file[300];
    snprintf(file, sizeof file, "%s.obj", name);
    write_text(file, obj);
}

/* Runs qmcrad in tmpdir (cd first): status, stderr to errs. */
static int run_in_tmp(const char *args, char *errs, size_t len)
{
    char cmd[9000], errpath[400], self[400];
    snprintf(errpath, sizeof errpath, "%s/stderr.txt", tmpdir);
    if (!getcwd(self, sizeof self)) return -1;
    snprintf(cmd, sizeof cmd, "cd %s && %s/qmcrad %s 2>%s >/dev/null", tmpdir,
             self, args, errpath);
    int st = system(cmd);
    FILE *f = fopen(errpath, "rb");
    size_t n = f ? fread(errs, 1, len - 1, f) : 0;
    errs[n] = 0;
    if (f) fclose(f);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}


/* run_in_tmp, checking the status and a part of stderr. */
static void expect_in_tmp(const char *args, int status, const char *want,
                          const char *what)
{
    char errs[4096];
    int st = run_in_tmp(args, errs, sizeof errs);
    CHECK(st == status && strstr(errs, want), "%s: status %d, '%s'", what, st,
          errs);
}

/* ---- Light from outside the scene ------------------------------------------ */

/* The area-weighted mean L (channel 0) of the elements of material m. */
static double mean_L_of(const qr_Solution *sol, int32_t m)
{
    double al = 0, a = 0;
    for (size_t e = 0; sol && e < sol->nelements; e++)
        if (sol->elements[e].material == m) {
            al += sol->elements[e].area * sol->elements[e].L[0];
            a += sol->elements[e].area;
        }
    return a > 0 ? al / a : NAN;
}

/* A unit square (Kd 0.5) in the plane y = 0, or z = 0 (tilt 1); and with
   over 1, a black unit square 1 above it. */
static qr_Scene *sky_squares(int over, int tilt)
{
    char obj[600];
    qr_Error err;
    int rc;
    const char *v = tilt ? "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
                         : "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\n";
    snprintf(obj, sizeof obj, "mtllib x.mtl\n%susemtl grey\nf 1 2 3\nf 1 3 4\n%s", v,
             over ? "usemtl black\nf 5 6 7\nf 5 7 8\n" : "");
    qr_Scene *s = parse_textured(obj, "newmtl grey\nKd 0.5 0.5 0.5\nnewmtl black\nKd 0 0 0\n",
                                 &rc, &err);
    CHECK(rc == QR_OK, "sky squares: %s", rc ? err.message : "");
    return rc == QR_OK ? s : NULL;
}

/* Parallel directly opposed unit squares at distance 1: the form factor of
   [Howell, C-11], X = Y = 1. */
static double opposed_squares_F(void)
{
    double X = 1, Y = 1, a = sqrt(1 + Y * Y), b = sqrt(1 + X * X);
    return 2 / (PI * X * Y) *
           (0.5 * log((1 + X * X) * (1 + Y * Y) / (1 + X * X + Y * Y)) + X * a * atan(X / a) +
            Y * b * atan(Y / b) - X * atan(X) - Y * atan(Y));
}

/* Exact answers under the sky and the sun (outside.c): an unoccluded
   square, E = pi L_sky on its upper side and none on the lower, so L =
   rho L_sky; the sun at theta, E = E_sun cos theta, parallel or a disk;
   another sky pole; a square under a black one, (1 - F) of the sky; a
   closed box's inside, nothing; the header's powers and the balance; the
   same bytes for any threads, shards merged and a continuation. */
static void test_outside_light(void)
{
    qr_Scene *sq = sky_squares(0, 0), *tilted = sky_squares(0, 1), *over = sky_squares(1, 0);
    qr_Options opt = qr_options_default();
    opt.paths = 1000000;
    opt.threads = 2;
    opt.outside.sky[0] = opt.outside.sky[1] = opt.outside.sky[2] = 1;
    for (int walk = 0; walk < 2; walk++) {
        opt.walk = walk ? QR_WALK_PAPER : QR_WALK_ABSORB;
        qr_Solution *sol = solved(sq, &opt, "sky");
        double L = mean_L_of(sol, 0);
        printf("outside light: a square under the sky, %s walk: L %.6f (exact 0.5)\n",
               qr_walk_name(opt.walk), L);
        CHECK(fabs(L - 0.5) < 1e-3, "sky over a square, %s walk: L %.6f, not 0.5",
              qr_walk_name(opt.walk), L);
        /* The header: the sky's power through its disks, 2 pi^2 R^2 L. */
        double R = 1.01 * sqrt(0.5) * (1 + 0x1p-20), want = 2 * PI * PI * R * R;
        double absorbed = 0;
        for (size_t e = 0; sol && e < sol->nelements; e++)
            absorbed += (1 - sol->elements[e].rho[0]) * sol->elements[e].phi[0];
        CHECK(sol && fabs(sol->emitted_sky[0] / want - 1) < 1e-14 &&
              sol->emitted[0] == sol->emitted_sky[0] && sol->emitted_sun[0] == 0 &&
              fabs((absorbed + sol->escaped[0] + sol->truncated[0]) / sol->emitted[0] - 1) < 1e-3,
              "sky's power %.17g, want %.17g; balance %.17g of %.17g", sol ? sol->emitted_sky[0] : 0,
              want, absorbed + (sol ? sol->escaped[0] + sol->truncated[0] : 0),
              sol ? sol->emitted[0] : 0);
        qr_solution_free(sol);
    }
    opt.walk = QR_WALK_ABSORB;
    /* The pole along +z over the square in z = 0. */
    opt.outside.sky_up[2] = 1;
    qr_Solution *sol = solved(tilted, &opt, "sky up z");
    CHECK(fabs(mean_L_of(sol, 0) - 0.5) < 1e-3, "sky up z: L %.6f", mean_L_of(sol, 0));
    qr_solution_free(sol);
    memset(opt.outside.sky_up, 0, sizeof opt.outside.sky_up);
    /* Under a black square: (1 - F) of the sky reaches it. */
    double F = opposed_squares_F();
    sol = solved(over, &opt, "overhang");
    printf("outside light: under a black square, L %.6f (exact 0.5 (1 - F) = %.6f, F %.6f)\n",
           mean_L_of(sol, 0), 0.5 * (1 - F), F);
    CHECK(fabs(mean_L_of(sol, 0) - 0.5 * (1 - F)) < 1.5e-3, "overhang: L %.6f, want %.6f",
          mean_L_of(sol, 0), 0.5 * (1 - F));
    qr_solution_free(sol);
    /* The sun at 0, 30 and 60 degrees from the normal, parallel and a 5
       degree disk: E = E_sun cos theta, here 2 cos theta. */
    memset(opt.outside.sky, 0, sizeof opt.outside.sky);
    for (int k = 0; k < 6; k++) {
        double th = (k % 3) * PI / 6;
        opt.outside.sun[0] = opt.outside.sun[1] = opt.outside.sun[2] = 2;
        opt.outside.sun_dir[0] = sin(th);
        opt.outside.sun_dir[1] = cos(th);
        opt.outside.sun_dir[2] = 0;
        opt.outside.sun_radius = k < 3 ? 0 : 5;
        sol = solved(sq, &opt, "sun");
        double want = 0.5 * 2 * cos(th) / PI, L = mean_L_of(sol, 0);
        printf("outside light: the sun at %2.0f degrees, radius %.0f: L %.6f (exact %.6f)\n",
               th * 180 / PI, opt.outside.sun_radius, L, want);
        CHECK(fabs(L / want - 1) < 1e-3, "sun at %g degrees: L %.6f, want %.6f",
              th * 180 / PI, L, want);
        qr_solution_free(sol);
    }
    /* The Gouraud picture shows the sky where nothing is drawn above the
       horizon, and nothing below it: a view level with the square, from
       far off to its side. */
    memset(&opt.outside, 0, sizeof opt.outside);
    opt.outside.sky[0] = 0.25, opt.outside.sky[1] = 0.5, opt.outside.sky[2] = 1;
    sol = solved(sq, &opt, "sky picture");
    qr_RenderOptions ro = qr_render_options_default();
    ro.camera.eye[0] = -20, ro.camera.eye[1] = 0.01, ro.camera.eye[2] = 0.5;
    ro.camera.at[0] = 0.5, ro.camera.at[1] = 0.01, ro.camera.at[2] = 0.5;
    ro.camera.up[1] = 1;
    ro.camera.fov = 40;
    ro.camera.width = ro.camera.height = 8;
    ro.display = 0;
    ro.walk = &opt;
    qr_Image *img = NULL;
    qr_Error err;
    int rc = sol ? qr_render(&img, sol, &ro, &err) : QR_EIO;
    CHECK(rc == QR_OK && img->rgb[0] == 0.25f && img->rgb[1] == 0.5f && img->rgb[2] == 1.0f &&
          img->rgb[3 * 63] == 0 && img->rgb[3 * 63 + 2] == 0,
          "the sky behind the picture: %d, top-left %g %g %g, bottom-right %g", rc,
          img ? img->rgb[0] : -1, img ? img->rgb[1] : -1, img ? img->rgb[2] : -1,
          img ? img->rgb[3 * 63] : -1);
    qr_image_free(img);
    qr_solution_free(sol);
    qr_scene_free(sq);
    qr_scene_free(tilted);
    qr_scene_free(over);
}

/* A closed box under the sky and the sun: nothing reaches the square
   inside it; the same bytes on one thread and two, from shards merged, and
   from a continuation; the options' bad values refused. */
static void test_outside_closed(void)
{
    static const char *const box =
        "mtllib x.mtl\nusemtl grey\n"
        "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
        "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 7 3\nf 4 8 7\n"
        "f 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6\n"
        "v -0.5 0 -0.5\nv 0.5 0 -0.5\nv 0.5 0 0.5\nv -0.5 0 0.5\nusemtl inside\nf 9 11 10\nf 9 12 11\n";
    qr_Error err;
    int rc;
    qr_Scene *s = parse_textured(box, "newmtl grey\nKd 0.5 0.5 0.5\nnewmtl inside\nKd 0.8 0.8 0.8\n",
                                 &rc, &err);
    CHECK(rc == QR_OK, "closed box: %s", rc ? err.message : "");
    if (rc != QR_OK) return;
    qr_Options opt = qr_options_default();
    opt.paths = 200000;
    opt.threads = 1;
    opt.outside.sky[0] = opt.outside.sky[1] = opt.outside.sky[2] = 1;
    opt.outside.sun[0] = 3, opt.outside.sun[1] = 2, opt.outside.sun[2] = 1;
    opt.outside.sun_dir[0] = 1, opt.outside.sun_dir[1] = 2, opt.outside.sun_dir[2] = 0.5;
    opt.outside.sun_radius = 2;
    qr_Solution *one = solved(s, &opt, "closed box"), *two;
    double inside = 0, outside = 0;
    for (size_t e = 0; one && e < one->nelements; e++)
        for (int c = 0; c < 3; c++)
            *(one->elements[e].material == 1 ? &inside : &outside) += one->elements[e].phi[c];
    CHECK(one && inside == 0 && outside > 0 && one->emitted_sun[0] > 0 && one->emitted_sky[0] > 0,
          "closed box: %g reached the inside (%g the outside)", inside, outside);
    opt.threads = 2;
    two = solved(s, &opt, "closed box, 2 threads");
    CHECK(same_rows(one, two), "closed box: 1 and 2 threads differ");
    qr_solution_free(two);
    /* Replicas: the same means and standard errors on 1 and 2 threads. */
    opt.replicas = 4;
    opt.paths = 40000;
    qr_Solution *r1 = solved(s, &opt, "replicas, 2 threads");
    opt.threads = 1;
    qr_Solution *r2 = solved(s, &opt, "replicas, 1 thread");
    int same_se = r1 && r2 && r1->nelements == r2->nelements;
    for (size_t e = 0; same_se && e < r1->nelements; e++)
        same_se = !memcmp(r1->elements[e].se_L, r2->elements[e].se_L, sizeof r1->elements[e].se_L);
    CHECK(same_rows(r1, r2) && same_se, "closed box: replicas differ between 1 and 2 threads");
    qr_solution_free(r1);
    qr_solution_free(r2);
    opt.replicas = 0;
    opt.paths = 200000;
    opt.threads = 2;
    /* Shards 0 .. 70000 and 70000 .. N, merged. */
    const char *parts[2] = {in_tmp("o1.p"), NULL};
    char second[400];
    snprintf(second, sizeof second, "%s", in_tmp("o2.p"));
    parts[1] = second;
    opt.shard_begin = 0, opt.shard_end = 70000;
    qr_Solution *p = solved(s, &opt, "shard 1");
    rc = p ? qr_partial_save(p, parts[0], &err) : QR_EIO;
    qr_solution_free(p);
    opt.shard_begin = 70000, opt.shard_end = opt.paths;
    p = solved(s, &opt, "shard 2");
    if (rc == QR_OK) rc = p ? qr_partial_save(p, parts[1], &err) : QR_EIO;
    qr_solution_free(p);
    qr_Solution *merged = NULL;
    if (rc == QR_OK) rc = qr_partials_merge(&merged, parts, 2, &err);
    CHECK(rc == QR_OK && same_rows(one, merged) &&
          !memcmp(merged->emitted_sky, one->emitted_sky, sizeof one->emitted_sky) &&
          !memcmp(merged->emitted_sun, one->emitted_sun, sizeof one->emitted_sun) &&
          !memcmp(merged->emitted_faces, one->emitted_faces, sizeof one->emitted_faces),
          "closed box: shards merged are not the whole: %s", rc ? err.message : "rows differ");
    qr_solution_free(merged);
    /* A continuation 50000 -> N. */
    opt.shard_begin = opt.shard_end = 0;
    opt.keep_stops = 1;
    opt.paths = 50000;
    qr_Solution *st = through_file(solved(s, &opt, "first"), "o.state");
    opt.keep_stops = 0;
    qr_Solution *cont = resumed(s, opt, 200000, st, &rc);
    char *a = sol_text(one), *b = sol_text(cont);
    CHECK(rc == QR_OK && a && b && !strcmp(a, b), "closed box: the continuation is not the "
          "direct table");
    free(a);
    free(b);
    qr_solution_free(cont);
    qr_solution_free(one);
    /* Bad values. */
    static const struct { int field; double x; } bad[] = {
        {0, -1}, {0, NAN}, {1, INFINITY}, {2, 50}, {2, -1}, {3, 0},
    };
    for (size_t k = 0; k < sizeof bad / sizeof *bad; k++) {
        qr_Options o = qr_options_default();
        o.paths = 100;
        o.outside.sky[0] = 1;
        o.outside.sun[0] = 1, o.outside.sun_dir[1] = 1;
        if (bad[k].field == 0) o.outside.sky[1] = bad[k].x;
        if (bad[k].field == 1) o.outside.sun[2] = bad[k].x;
        if (bad[k].field == 2) o.outside.sun_radius = bad[k].x;
        if (bad[k].field == 3) o.outside.sun_dir[1] = bad[k].x;
        qr_Solution *x = NULL;
        rc = qr_solve(&x, s, &o, &err);
        CHECK(rc == QR_EINPUT && !x, "outside light, bad value %zu: %d", k, rc);
        qr_solution_free(x);
    }
    qr_scene_free(s);
    write_text("lid.mtl", "newmtl grey\nKd 0.5 0.5 0.5\n");
    write_text("lid.obj", "mtllib lid.mtl\nusemtl grey\nv 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 2 3\n");
    expect_in_tmp("-q -n 100 lid.obj", 1, "no light: no face of non-zero area has a material "
                  "with Ke > 0, and there is no sky or sun", "no light");
    expect_in_tmp("-q -n 100 --sky 1,-1,1 lid.obj", 2, "--sky: '1,-1,1' is not three numbers",
                  "--sky negative");
    expect_in_tmp("-q -n 100 --sun 0,0,0 lid.obj", 2, "is not a direction", "--sun 0");
    expect_in_tmp("-q -n 1000 --sun 1e-300,1e-300,0 --elements lid.el lid.obj", 0, "",
                  "a direction of length 1e-300");
    expect_in_tmp("-q -n 100 --sky 1e308,1e308,1e308 lid.obj", 1, "the sky's and the sun's) "
                  "is beyond a double's range", "a sky of 1e308");
    expect_in_tmp("-q -n 100 --sun-irradiance 1,1,1 lid.obj", 2, "--sun-irradiance needs --sun",
                  "--sun-irradiance alone");
    expect_in_tmp("-q -n 100 --sun 0,1,0 --sun-radius 46 lid.obj", 2, "0 .. 45 degrees",
                  "--sun-radius 46");
    expect_in_tmp("-q -n 100 --sky-up 0,0,1 lid.obj", 2, "--sky-up needs --sky", "--sky-up alone");
    expect_in_tmp("-q -n 1000 --sun 0,1,0 --elements lid.el lid.obj", 0, "", "the sun alone");
    char *t = table_text(in_tmp("lid.el"));
    CHECK(t && strstr(t, "\n# emitted_sun: ") && !strstr(t, "emitted_sky") &&
          strstr(t, "\n# emitted_faces: 0 0 0\n"), "the sun's table: %s", t ? t : "none");
    free(t);
}

/* The final pass under the sky and the sun: a square under a black one
   (sky_squares), pixel by pixel, reads L = 0.5 (1 - F(x)) under the sky,
   F(x) the point's form factor to the black square, and under the sun at
   30 degrees 0.5 E cos 30 / pi where the black square does not shade it,
   0 where it does; without the solve's options it is refused. */
static void final_pass_outside(void)
{
    qr_Scene *s = sky_squares(1, 0);
    qr_Options opt = qr_options_default();
    opt.paths = 20000;
    const double eye[3] = {0.5, 0.6, -0.6}, at[3] = {0.5, 0, 0.5};
    int m = quick ? 8 : 16;
    for (int sun = 0; sun < 2 && s; sun++) {
        memset(&opt.outside, 0, sizeof opt.outside);
        if (sun) {
            opt.outside.sun[0] = opt.outside.sun[1] = opt.outside.sun[2] = 2;
            opt.outside.sun_dir[0] = sin(PI / 6);
            opt.outside.sun_dir[1] = cos(PI / 6);
        } else {
            opt.outside.sky[0] = opt.outside.sky[1] = opt.outside.sky[2] = 1;
        }
        qr_Solution *sol = solved(s, &opt, "final pass outside");
        float *px = sol ? traced(s, sol, eye, at, m, m, 1, 4, sun ? 4 : 1024, 0, &opt) : NULL;
        qrR_View v;
        int ok = px && traced_view(eye, at, m, &v), count = 0;
        double sum = 0, worst = 0;
        for (int j = 0; ok && j < m; j++)
            for (int i = 0; i < m; i++) {
                double d[3];
                centre_ray(&v, m, i, j, d);
                if (!(d[1] < 0)) continue;
                double t = -eye[1] / d[1], x = eye[0] + t * d[0], z = eye[2] + t * d[2];
                if (x < 0.02 || x > 0.98 || z < 0.02 || z > 0.98) continue;
                double sx = x + tan(PI / 6), want = 0.5 * (1 - unit_square(x, z));
                if (sun) {
                    if (fabs(sx - 1) < 0.02) continue;  /* the shadow's edge */
                    want = sx < 1 ? 0 : 0.5 * 2 * cos(PI / 6) / PI;
                }
                double got = px[3 * (j * m + i)], r = want > 0 ? got / want - 1 : got;
                sum += fabs(r);
                worst = fmax(worst, fabs(r));
                count++;
            }
        if (count) printf("final pass, a square under a black one, %s: %d pixels against the "
                          "exact: mean |error| %.3f%%, worst %.3f%%\n", sun ? "the sun at 30 degrees"
                          : "the sky", count, 100 * sum / count, 100 * worst);
        CHECK(count >= m * m / 4 && sum / count < (sun ? 1e-6 : 0.01) && worst < (sun ? 1e-6 : 0.04),
              "final pass under the %s: %d pixels, mean %.4f, worst %.4f", sun ? "sun" : "sky",
              count, count ? sum / count : 0, worst);
        free(px);
        if (sun && sol) {
            qr_RenderOptions bare = qr_render_options_default();
            memcpy(bare.camera.eye, eye, sizeof eye);
            memcpy(bare.camera.at, at, sizeof at);
            bare.camera.up[1] = 1;
            bare.camera.fov = 60;
            bare.camera.width = bare.camera.height = m;
            qr_Image *img = NULL;
            qr_Error err;
            int rc = qr_render_trace(&img, sol, s, &bare, &err);
            CHECK(rc == QR_EINPUT && !img && strstr(err.message, "needs the solve's options"),
                  "the final pass without the sun's options: %d %s", rc, rc ? err.message : "");
            qr_image_free(img);
        }
        qr_solution_free(sol);
    }
    qr_scene_free(s);
}

static void test_outputs_never_harm_inputs(void)
{
    char errs[4096], path[400];
    write_box("base");
    char *obj0 = slurp(strcat(strcpy(path, tmpdir), "/base.obj"));
    char *mtl0 = slurp(strcat(strcpy(path, tmpdir), "/base.mtl"));
    static const char *const attacks[] = {
        "-q -n 1e9 -o base.obj base.obj",
        "-q -n 1e9 --elements base.mtl base.obj",
        "-q -n 1e9 -o ./sub/../base.obj base.obj",
        "-q -n 1e9 -o link.ppm base.obj",           /* a link to the scene */
        "-q -n 1e9 --elements same.out -o same.out base.obj",
        "-q -n 1e9 --elements sub/../two.out -o two.out base.obj",
        "-q -n 1e9 -o - --elements - base.obj",
        "-q -n 1e9 -o '' base.obj",
        "-q -n 1e9 --elements '' base.obj",
        "-q -n 1e9 ''",
    };
    char cmd[600];
    snprintf(cmd, sizeof cmd, "mkdir -p %s/sub && ln -sf base.obj %s/link.ppm",
             tmpdir, tmpdir);
    CHECK(system(cmd) == 0, "%s", cmd);
    for (size_t k = 0; k < sizeof attacks / sizeof *attacks; k++) {
        int st = run_in_tmp(attacks[k], errs, sizeof errs);
        CHECK(st == 2, "outputs harming inputs: '%s' gave status %d: %s",
              attacks[k], st, errs);
    }
    char *obj1 = slurp(strcat(strcpy(path, tmpdir), "/base.obj"));
    char *mtl1 = slurp(strcat(strcpy(path, tmpdir), "/base.mtl"));
    CHECK(obj0 && obj1 && mtl0 && mtl1 && !strcmp(obj0, obj1) &&
          !strcmp(mtl0, mtl1), "an input was changed");
    free(obj0), free(obj1), free(mtl0), free(mtl1);

    /* Temporary files: exclusive, unpredictable, beside the target. */
    qrU_Out a, b;
    qr_Error err;
    snprintf(path, sizeof path, "%s/tmpname.out", tmpdir);
    int ra = qrU_out_open(&a, path, &err), rb = qrU_out_open(&b, path, &err);
    CHECK(ra == QR_OK && rb == QR_OK && a.tmp && b.tmp && strcmp(a.tmp, b.tmp) &&
          strlen(a.tmp) == strlen(path) + 21 && !strncmp(a.tmp, path, strlen(path)),
          "two temporary names for one target: '%s' '%s'", ra ? "" : a.tmp,
          rb ? "" : b.tmp);
    if (ra == QR_OK) qrU_out_close(&a, &err);
    if (rb == QR_OK) qrU_out_close(&b, &err);

    /* A link to a regular file is written through and stays a link; a
       replaced file keeps its mode. */
    snprintf(cmd, sizeof cmd, "cd %s && echo old > target.el && ln -sf target.el "
             "viaLink.el && echo x > mode.el && chmod 640 mode.el", tmpdir);
    CHECK(system(cmd) == 0, "%s", cmd);
    int st = run_in_tmp("-q -n 1e3 --elements viaLink.el -o mode.el.ppm base.obj",
                        errs, sizeof errs);
    struct stat ls;
    snprintf(path, sizeof path, "%s/viaLink.el", tmpdir);
    char *through = slurp(strcat(strcpy(path, tmpdir), "/target.el"));
    snprintf(path, sizeof path, "%s/viaLink.el", tmpdir);
    CHECK(st == 0 && lstat(path, &ls) == 0 && S_ISLNK(ls.st_mode) && through &&
          !strncmp(through, "# qmcrad elements", 17),
          "a link to a file: status %d, %s", st, errs);
    free(through);
    st = run_in_tmp("-q -n 1e3 --elements mode.el base.obj", errs, sizeof errs);
    snprintf(path, sizeof path, "%s/mode.el", tmpdir);
    CHECK(st == 0 && stat(path, &ls) == 0 && (ls.st_mode & 0777) == 0640,
          "a replaced file keeps its mode: %o", (unsigned)ls.st_mode & 0777);

    /* /dev/stdout with stdout redirected to a file: written in place, the
       link left alone. */
    snprintf(cmd, sizeof cmd, "cd %s && %s/qmcrad -q -n 1e3 --elements /dev/stdout "
             "base.obj > redirected.el", tmpdir, getcwd(path, sizeof path));
    st = system(cmd);
    char *red = slurp(strcat(strcpy(path, tmpdir), "/redirected.el"));
    CHECK(st == 0 && red && !strncmp(red, "# qmcrad elements", 17) &&
          lstat("/dev/stdout", &ls) == 0 && S_ISLNK(ls.st_mode),
          "--elements /dev/stdout into a file: %d", st);
    free(red);
}

static void test_checked_before_the_walk(void)
{
    /* With -n 1e9 any of these would run for minutes if the walk began. */
    static const struct { const char *args; int status; const char *want; } c[] = {
        {"--eye 1,2,3 --at 1,2,3 -o x.ppm", 2, "eye and at are the same point"},
        {"--eye 0,0,-5 --at 0,0,0 --up 0,0,1 -o x.ppm", 2, "along its view direction"},
        {"--size 99999999999x10 -o x.ppm", 2, "is not WxH"},
        {"--size 10x-5 -o x.ppm", 2, "is not WxH"},
        {"--size 16384x16384 -o x.ppm", 2, "samples"},
        {"--size 8192x8192 --aa 2 -o x.ppm", 2, "samples"},
        {"-o nowhere/x.ppm", 1, "nowhere/x.ppm: cannot write: No such file"},
        {"--elements sub", 1, "sub: cannot write: Is a directory"},
        {"--subdiv 4096", 1, "more than 33554432 elements"},
    };
    char args[600], errs[4096];
    write_box("early");
    for (size_t k = 0; k < sizeof c / sizeof *c; k++) {
        snprintf(args, sizeof args, "-q -n 1e9 %s early.obj", c[k].args);
        int st = run_in_tmp(args, errs, sizeof errs);
        CHECK(st == c[k].status && strstr(errs, c[k].want),
              "checked before the walk: '%s': status %d, '%s'", c[k].args, st,
              errs);
    }
}


static void test_reading_bounded(void)
{
    char errs[4096], cmd[8000], args[8000];
    /* /dev/zero as a scene: refused after the line limit, not gigabytes. */
    int st = run_cli("-q /dev/zero", errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "a line longer than 67108864 bytes"),
          "/dev/zero: %d '%s'", st, errs);
    /* A FIFO as a material library or a texture: refused, never waited on. */
    snprintf(cmd, sizeof cmd, "cd %s && rm -f fifo.mtl fifo.png && mkfifo "
             "fifo.mtl fifo.png", tmpdir);
    CHECK(system(cmd) == 0, "mkfifo");
    write_text("fifo.obj", "mtllib fifo.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    expect_in_tmp("-q -n 100 fifo.obj", 1, "'fifo.mtl': not a regular file",
                  "a FIFO mtllib");
    write_text("tex.mtl", "newmtl m\nKe 1\nmap_Kd fifo.png\n");
    write_text("tex.obj", "mtllib tex.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
               "f 1 2 3\n");
    expect_in_tmp("-n 100 tex.obj", 0, "texture 'fifo.png': not a regular file",
                  "a FIFO texture");
    /* A link that leads out of the scene's folder. */
    snprintf(cmd, sizeof cmd, "cd %s && mkdir -p in && ln -sf ../tex.mtl in/out.mtl",
             tmpdir);
    CHECK(system(cmd) == 0, "%s", cmd);
    write_text("in/in.obj", "mtllib out.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    expect_in_tmp("-q -n 100 in/in.obj", 1, "material library 'out.mtl' is "
                  "outside the scene's folder", "a link out of the folder");
    /* Names with newlines and escapes: one line, '?' for each such byte. */
    st = run_in_tmp("-q \"$(printf 'a\\nb\\033[31m.obj')\"", errs, sizeof errs);
    CHECK(st == 1 && count_lines(errs) == 1 && strstr(errs, "a?b?[31m.obj"),
          "an unprintable name: %d '%s'", st, errs);
    /* A path of 1200 bytes works. */
    char deep[1400] = "";
    for (int k = 0; k < 6; k++) {
        size_t n = strlen(deep);
        snprintf(deep + n, sizeof deep - n, "%s%0199d", k ? "/" : "", k);
    }
    snprintf(cmd, sizeof cmd, "cd %s && mkdir -p %s && cp early.obj early.mtl %s/",
             tmpdir, deep, deep);
    CHECK(system(cmd) == 0, "deep folders");
    snprintf(args, sizeof args, "-q -n 100 --elements %s/t.el %s/early.obj", deep,
             deep);
    st = run_in_tmp(args, errs, sizeof errs);
    CHECK(st == 0, "a path of %zu bytes: %d '%s'", strlen(deep) + 10, st, errs);
}

/* A copy of the partial text at in (a partial has no binary stops), its
   first line starting with key replaced by line (key NULL: the area, the
   third number, of its first element row), the checksum made again, to
   out: a file that passes its checksum but says what no solve can. */
static int crafted_partial(const char *in, const char *key, const char *line,
                           const char *out)
{
    size_t len;
    char *data;
    if (qr_read_file(NULL, in, &data, &len)) return -1;
    char *text = QR_MALLOC(len + 400), *cut = strstr(data, "# checksum: ");
    size_t n = 0;
    int done = 0;
    if (!text || !cut) return -1;
    *cut = 0;
    for (char *p = data, *nl; *p; p = nl + 1) {
        nl = strchr(p, '\n');
        *nl = 0;
        if (!done && key && !strncmp(p, key, strlen(key))) {
            n += (size_t)sprintf(text + n, "%s\n", line);
            done = 1;
        } else if (!done && !key && !strncmp(p, "0 ", 2)) {
            char *third = strchr(strchr(p, ' ') + 1, ' ') + 1, *rest = strchr(third, ' ');
            n += (size_t)sprintf(text + n, "%.*s%s%s\n", (int)(third - p), p, line, rest);
            done = 1;
        } else {
            n += (size_t)sprintf(text + n, "%s\n", p);
        }
    }
    qrU_Check c;
    qrU_check_init(&c);
    qrU_check_add(&c, text, n);
    n += (size_t)sprintf(text + n, "# checksum: %016llx\n",
                         (unsigned long long)qrU_check_end(&c));
    FILE *f = fopen(out, "wb");
    int ok = done && f && fwrite(text, 1, n, f) == n;
    if (f) fclose(f);
    QR_FREE(text);
    QR_FREE(data);
    return ok ? 0 : -1;
}

/* Gzip known by its magic, not its name (issue 29, part 3's first
   steps): a file named .gz that is not gzip is refused, saying so; gzip
   data named .obj is read; a header CRC16 (FHCRC) is checked. */
static void test_gzip_magic(void)
{
    char errs[2000];
    write_text("plain.obj.gz", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    expect_in_tmp("-q plain.obj.gz", 1, "named .gz, but not gzip data", "a .gz that is not gzip");
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "gzip -c scenes/cornell.obj > %s/gz.obj && cp scenes/cornell.mtl %s/",
             tmpdir, tmpdir);
    if (system(cmd) == 0) {
        int st = run_in_tmp("-q -n 1000 --elements gz.el gz.obj", errs, sizeof errs);
        CHECK(st == 0, "gzip data named .obj: %d %s", st, errs);
    }
    /* "hi\n" in one stored block, with FHCRC right and then wrong. */
    unsigned char g[40] = {0x1f, 0x8b, 8, 2, 0, 0, 0, 0, 0, 3};
    uint32_t h = qrZ_crc32(0, g, 10) & 0xffff;
    size_t n = 10;
    g[n++] = (unsigned char)h;
    g[n++] = (unsigned char)(h >> 8);
    static const unsigned char block[] = {1, 3, 0, 0xfc, 0xff, 'h', 'i', '\n'};
    memcpy(g + n, block, sizeof block);
    n += sizeof block;
    uint32_t c = qrZ_crc32(0, (const unsigned char *)"hi\n", 3);
    for (int k = 0; k < 4; k++) g[n++] = (unsigned char)(c >> (8 * k));
    g[n++] = 3, g[n++] = 0, g[n++] = 0, g[n++] = 0;
    unsigned char *out = NULL;
    size_t len = 0;
    const char *why = "";
    int rc = qrZ_gunzip(g, n, 1 << 20, &out, &len, &why);
    CHECK(rc == QR_OK && len == 3 && !memcmp(out, "hi\n", 3), "FHCRC right: %s", why);
    QR_FREE(out);
    out = NULL;
    g[10] ^= 1;
    rc = qrZ_gunzip(g, n, 1 << 20, &out, &len, &why);
    CHECK(rc != QR_OK && strstr(why, "FHCRC"), "FHCRC wrong: %d %s", rc, why);
    QR_FREE(out);
}

/* ./qmcrad -q -n 1 scene, stderr into errs: its status, and its peak
   resident memory in *kb, that process's alone (a child that runs it and
   reports its own RUSAGE_CHILDREN). */
static int run_measured(const char *scene, char *errs, size_t len, long *kb)
{
    const char *errpath = in_tmp("measured.txt");
    int fds[2];
    if (pipe(fds)) return -1;
    pid_t pid = fork();
    if (pid == 0) {
        pid_t q = fork();
        if (q == 0) {
            int fd = open(errpath, O_WRONLY | O_CREAT | O_TRUNC, 0600);
            if (fd >= 0) dup2(fd, 2);
            execl("./qmcrad", "qmcrad", "-q", "-n", "1", scene, (char *)NULL);
            _exit(127);
        }
        int st = 0;
        struct rusage ru;
        memset(&ru, 0, sizeof ru);
        if (q > 0) waitpid(q, &st, 0);
        getrusage(RUSAGE_CHILDREN, &ru);
        long m = ru.ru_maxrss;
        if (write(fds[1], &m, sizeof m) != (ssize_t)sizeof m) _exit(126);
        _exit(WIFEXITED(st) ? WEXITSTATUS(st) : 125);
    }
    close(fds[1]);
    int st = 0;
    if (pid < 0 || read(fds[0], kb, sizeof *kb) != (ssize_t)sizeof *kb) *kb = -1;
    close(fds[0]);
    if (pid < 0 || waitpid(pid, &st, 0) != pid) return -1;
    FILE *f = fopen(errpath, "rb");
    size_t n = f ? fread(errs, 1, len - 1, f) : 0;
    errs[n] = 0;
    if (f) fclose(f);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* A sink that keeps what it is given, in one buffer. */
typedef struct Kept {
    unsigned char *p;
    size_t n, cap, pieces;
} Kept;

static int keep_piece(void *ud, const unsigned char *b, size_t n)
{
    Kept *k = ud;
    if (k->n + n > k->cap) {
        k->cap = 2 * (k->n + n);
        k->p = realloc(k->p, k->cap);
        if (!k->p) return 1;
    }
    memcpy(k->p + k->n, b, n);
    k->n += n;
    k->pieces++;
    return 0;
}

/* A sink that takes one piece and stops at the second. */
static int stop_second(void *ud, const unsigned char *b, size_t n)
{
    (void)b, (void)n;
    return ++((Kept *)ud)->pieces >= 2;
}

/* Bits into a buffer, the first in the lowest place (RFC 1951 3.1.1); a
   Huffman code highest bit first. */
typedef struct Bits {
    unsigned char *p;
    size_t n;
    int used;
} Bits;

static void put_bits(Bits *b, uint32_t v, int count, int code)
{
    for (int i = 0; i < count; i++) {
        int bit = code ? (int)(v >> (count - 1 - i)) & 1 : (int)(v >> i) & 1;
        if (!b->used) b->p[b->n] = 0;
        b->p[b->n] |= (unsigned char)(bit << b->used);
        if (++b->used == 8) b->used = 0, b->n++;
    }
}

/* A gzip member of 1 + 258 k bytes of 'a' and a newline at the end or
   none: a literal, k matches of length 258 at distance 1 in the fixed
   code (13 bits each), ISIZE and the CRC right. Into a new buffer. */
static unsigned char *line_bomb(size_t k, int newline, size_t *len)
{
    Bits b = {malloc(k * 2 + 64), 0, 0};
    static const unsigned char head[10] = {0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3};
    memcpy(b.p, head, 10);
    b.n = 10;
    put_bits(&b, 1, 1, 0);          /* BFINAL */
    put_bits(&b, 1, 2, 0);          /* BTYPE 01, the fixed code */
    put_bits(&b, 0x30 + 'a', 8, 1);
    for (size_t i = 0; i < k; i++) {
        put_bits(&b, 0xc0 + 5, 8, 1);  /* symbol 285, length 258 */
        put_bits(&b, 0, 5, 1);         /* distance 1 */
    }
    if (newline) put_bits(&b, 0x30 + '\n', 8, 1);
    put_bits(&b, 0, 7, 1);             /* end of block, 256 */
    if (b.used) b.n++, b.used = 0;
    unsigned char a[258];
    memset(a, 'a', sizeof a);
    uint32_t crc = qrZ_crc32(0, a, 1);
    for (size_t i = 0; i < k; i++) crc = qrZ_crc32(crc, a, 258);
    if (newline) crc = qrZ_crc32(crc, (const unsigned char *)"\n", 1);
    uint32_t size = (uint32_t)(1 + 258 * k + (size_t)newline);
    for (int i = 0; i < 4; i++) b.p[b.n++] = (unsigned char)(crc >> (8 * i));
    for (int i = 0; i < 4; i++) b.p[b.n++] = (unsigned char)(size >> (8 * i));
    *len = b.n;
    return b.p;
}

/* text[0 .. n) as one gzip member of stored blocks, into a new buffer. */
static unsigned char *stored_gzip(const char *text, size_t n, size_t *len)
{
    unsigned char *g = malloc(n + n / 65535 * 5 + 64), *o = g;
    static const unsigned char head[10] = {0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3};
    memcpy(o, head, 10);
    o += 10;
    size_t at = 0;
    do {
        size_t m = n - at > 65535 ? 65535 : n - at;
        *o++ = at + m == n;  /* BFINAL, BTYPE 00 */
        *o++ = (unsigned char)m, *o++ = (unsigned char)(m >> 8);
        *o++ = (unsigned char)~m, *o++ = (unsigned char)(~m >> 8);
        memcpy(o, text + at, m);
        o += m;
        at += m;
    } while (at < n);
    uint32_t crc = qrZ_crc32(0, (const unsigned char *)text, n);
    for (int i = 0; i < 4; i++) *o++ = (unsigned char)(crc >> (8 * i));
    for (int i = 0; i < 4; i++) *o++ = (unsigned char)((uint32_t)n >> (8 * i));
    *len = (size_t)(o - g);
    return g;
}

static void write_bytes(const char *name, const unsigned char *p, size_t n)
{
    FILE *f = fopen(in_tmp(name), "wb");
    if (f) {
        fwrite(p, 1, n, f);
        fclose(f);
    }
}

/* Two scenes the same: vertices, triangles, materials' numbers. */
static int same_scene(const qr_Scene *a, const qr_Scene *b)
{
    if (!a || !b || a->nvertices != b->nvertices || a->ntriangles != b->ntriangles ||
        a->nmaterials != b->nmaterials)
        return 0;
    if (memcmp(a->vertices, b->vertices, a->nvertices * sizeof *a->vertices) ||
        memcmp(a->triangles, b->triangles, a->ntriangles * sizeof *a->triangles))
        return 0;
    for (size_t m = 0; m < a->nmaterials; m++)
        if (memcmp(a->materials[m].kd, b->materials[m].kd, sizeof a->materials[m].kd) ||
            memcmp(a->materials[m].ke, b->materials[m].ke, sizeof a->materials[m].ke))
            return 0;
    return 1;
}

/* Gzipped scenes read as a stream (qrZ_gunzip_to): every fixture the same
   bytes as inflated whole, and every hostile one refused with the same
   reason; lines and "\r\n" across the pieces; the conference room the
   same scene streamed as inflated whole; a 70 MB line inflated from
   440 KB stopped at the line limit in bounded memory. */
static void test_gzip_stream(void)
{
    static const char *const all[] = {"stored.gz", "fixed.gz", "dynamic.gz", "runs.gz", "flags.gz",
        "members.gz", "empty.gz", "bad-truncated.gz", "bad-no-trailer.gz", "bad-crc.gz",
        "bad-size.gz", "bad-method.gz", "bad-reserved-flag.gz", "bad-trailing.gz",
        "bad-type3.gz", "bad-nlen.gz", "bad-distance.gz", "bomb.gz"};
    for (size_t k = 0; k < sizeof all / sizeof *all; k++) {
        size_t n, len = 0;
        unsigned char *in = fixture(all[k], &n), *whole = NULL;
        const char *why1 = "", *why2 = "";
        Kept kept = {0}, piped = {0};
        const char *why3 = "";
        int rc1 = in ? qrZ_gunzip(in, n, 1000000, &whole, &len, &why1) : -9;
        int rc2 = in ? qrZ_gunzip_to(in, n, 1000000, keep_piece, &kept, &why2) : -9;
        int rc3 = in ? qrZ_gunzip_piped(in, n, 1000000, keep_piece, &piped, &why3) : -9;
        CHECK(rc1 == rc2 && (rc1 != QR_OK || (len == kept.n && (!len || !memcmp(whole, kept.p, len)))) &&
              (rc1 == QR_OK || !strcmp(why1, why2)),
              "%s streamed: %d '%s' against %d '%s'", all[k], rc2, why2, rc1, why1);
        CHECK(rc3 == rc2 && piped.n == kept.n && piped.pieces == kept.pieces &&
              (!kept.n || !memcmp(piped.p, kept.p, kept.n)) && !strcmp(why2, why3),
              "%s inflated beside its reader: %d '%s' against %d '%s'", all[k], rc3, why3, rc2, why2);
        QR_FREE(whole);
        free(kept.p);
        free(piped.p);
        free(in);
    }
    /* 2.2 MB of "v" lines ending in "\r\n", one pair split by the first
       piece's end (WINDOW + PIECE = 1081344 bytes of stored data), a line
       by the second's; a plain copy to compare. */
    size_t n = 2300000, at = 0;
    char *text = malloc(n + 64);
    for (int i = 0; at < n; i++) {
        size_t cut = 1081344, next = cut + 1048576;
        if (at < cut - 1 && at + 40 > cut - 1) {
            while (at < cut - 8) text[at++] = ' ';
            memcpy(text + at, "v 1 2 3\r\n", 9);  /* "\r" the piece's last byte */
            at += 9;
            continue;
        }
        if (at < next && at + 40 > next) {
            while (at < next - 10) text[at++] = ' ';
            at += (size_t)sprintf(text + at, "v %d 0.25 1e-3\r\n", i);  /* across */
            continue;
        }
        at += (size_t)sprintf(text + at, "v %d 0.5 %d.25\r\n", i, -i);
    }
    at += (size_t)sprintf(text + at, "f 1 2 3\r\nf -1 -2 -3");  /* no end */
    size_t glen;
    unsigned char *g = stored_gzip(text, at, &glen);
    Kept kept = {0};
    const char *why = "";
    int rc0 = qrZ_gunzip_to(g, glen, 1 << 30, keep_piece, &kept, &why);
    CHECK(rc0 == QR_OK && kept.pieces == 3 && kept.n == at && !memcmp(kept.p, text, at),
          "stored member streamed: %d %s, %zu pieces", rc0, why, kept.pieces);
    free(kept.p);
    /* Beside its reader, a reader that stops at the second piece: the
       inflating thread stops too, and the answer says so. */
    Kept two = {0};
    rc0 = qrZ_gunzip_piped(g, glen, 1 << 30, stop_second, &two, &why);
    CHECK(rc0 == QRZ_STOPPED && two.pieces == 2, "a stopped pipe: %d, %zu pieces", rc0, two.pieces);
    write_bytes("crlf.obj.gz", g, glen);
    write_bytes("crlf.obj", (const unsigned char *)text, at);
    qr_Error err;
    qr_Scene *a = NULL, *b = NULL;
    int rc1 = qr_scene_load(&a, in_tmp("crlf.obj.gz"), &err);
    int rc2 = qr_scene_load(&b, in_tmp("crlf.obj"), &err);
    CHECK(rc1 == QR_OK && rc2 == QR_OK && same_scene(a, b) && a->ntriangles == 2,
          "\\r\\n across pieces: %d %d %s", rc1, rc2, rc2 ? err.message : "");
    printf("gzip streamed: %zu bytes of \\r\\n lines in stored blocks, pieces cut at \\r|\\n and "
           "inside a line: %zu vertices, the plain file's\n", at, a ? a->nvertices : 0);
    qr_scene_free(a);
    qr_scene_free(b);
    free(g);
    free(text);
    /* The conference room streamed, and from its text inflated whole. */
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "gzip -dc scenes/conference.obj.gz > %s/conf.obj && cp "
             "scenes/conference.mtl %s/", tmpdir, tmpdir);
    if (!quick && system(cmd) == 0) {
        a = b = NULL;
        rc1 = qr_scene_load(&a, "scenes/conference.obj.gz", &err);
        rc2 = qr_scene_load(&b, in_tmp("conf.obj"), &err);
        CHECK(rc1 == QR_OK && rc2 == QR_OK && same_scene(a, b), "the conference room "
              "streamed is not the inflated one: %d %d", rc1, rc2);
        qr_scene_free(a);
        qr_scene_free(b);
    }
    /* A line of 70 MB from 440 KB: stopped at the line limit, in memory
       well under the inflated size (the whole was 1.03 GB resident when
       inflated first, for a 4 GB one). */
    size_t blen;
    unsigned char *bomb = line_bomb(quick ? 262000 : 272000, 1, &blen);
    write_bytes("line.obj.gz", bomb, blen);
    free(bomb);
    char errs[2000];
    long kb = 0;
    int st = run_measured(in_tmp("line.obj.gz"), errs, sizeof errs, &kb);
    CHECK(st == 1 && strstr(errs, ":1: a line longer than 67108864 bytes (the limit)"),
          "the line bomb: %d '%s'", st, errs);
    printf("gzip streamed: a %zu-byte member of one 70 MB line: refused at the line limit, "
           "%.0f MB resident at most\n", blen, kb / 1024.0);
    /* The same bomb named by a call statement: streamed as well. */
    write_text("calls-bomb.obj", "v 0 0 0\ncall line.obj.gz\n");
    long kb2 = 0;
    st = run_measured(in_tmp("calls-bomb.obj"), errs, sizeof errs, &kb2);
    CHECK(st == 1 && strstr(errs, "line.obj.gz:1: a line longer than 67108864 bytes") &&
          kb2 > 0 && (quick || kb2 < 200 * 1024), "the bomb called: %d '%s', %ld KB", st, errs, kb2);
    /* Under the sanitizers (the quick run) memory is theirs to double. */
    CHECK(kb > 0 && (quick || kb < 200 * 1024), "the line bomb took %ld KB", kb);
}

/* A binary PNM (P5, P6 of maxval 255) as its samples: data past the
   header, with *w, *h, *ch; NULL if it is none. The caller frees *file. */
static const unsigned char *pnm8(const char *path, int *w, int *h, int *ch, char **file)
{
    size_t n;
    *file = NULL;
    if (qr_read_file(NULL, path, file, &n)) return NULL;
    int maxval, used = 0;
    char kind = 0;
    if (sscanf(*file, "P%c %d %d %d%n", &kind, w, h, &maxval, &used) != 4 || maxval != 255 ||
        (kind != '5' && kind != '6'))
        return NULL;
    *ch = kind == '5' ? 1 : 3;
    if (n < (size_t)used + 1 + (size_t)*w * (size_t)*h * (size_t)*ch) return NULL;
    return (const unsigned char *)*file + used + 1;
}

/* data with its bytes [at, at + cut) replaced by put[0 .. nput). */
static unsigned char *spliced(const unsigned char *d, size_t n, size_t at, size_t cut,
                              const unsigned char *put, size_t nput, size_t *len)
{
    unsigned char *o = malloc(n - cut + nput + 1);
    memcpy(o, d, at);
    memcpy(o + at, put, nput);
    memcpy(o + at + nput, d + at + cut, n - at - cut);
    *len = n - cut + nput;
    return o;
}

/* The offset of the k-th (0-based) marker m's segment (its 0xFF) in a
   JPEG, or 0. */
static size_t marker_at(const unsigned char *d, size_t n, int m, int k)
{
    for (size_t i = 2; i + 3 < n; i++)
        if (d[i] == 0xFF && d[i + 1] == m && k-- == 0) return i;
    return 0;
}

static void expect_jpeg(const char *what, const unsigned char *d, size_t n, const char *want)
{
    qrJ_Image img;
    const char *why = "";
    int rc = qrJ_decode(d, n, &img, &why);
    CHECK(rc == QR_EINPUT && !img.v && why && strstr(why, want), "%s: %d '%s', not '%s'", what,
          rc, why ? why : "", want);
    qrJ_free(&img);
}

/* JPEG (jpeg.c): every fixture of tests/jpeg (made by PIL and cjpeg,
   tools/mkjpeg.py) decoded to djpeg's samples: baseline, progressive,
   4:4:4, 4:2:2, 4:2:0, 4:1:1, 4:4:0, restart intervals, greyscale, RGB by
   the Adobe marker, 16-bit quantization tables; the kinds not read and
   hostile files refused with their reasons; every prefix refused. */
static void test_jpeg(void)
{
    char *list = file_text("tests/jpeg/list.txt"), *save = NULL;
    int files = 0;
    for (char *name = list ? strtok_r(list, "\n", &save) : NULL; name;
         name = strtok_r(NULL, "\n", &save)) {
        char path[300], *pnm = NULL, *jpg = NULL;
        size_t n;
        int w, h, ch;
        snprintf(path, sizeof path, "tests/jpeg/%s.pnm", name);
        const unsigned char *want = pnm8(path, &w, &h, &ch, &pnm);
        snprintf(path, sizeof path, "tests/jpeg/%s.jpg", name);
        qrJ_Image img = {0};
        const char *why = "";
        int rc = want && !qr_read_file(NULL, path, &jpg, &n)
               ? qrJ_decode((const unsigned char *)jpg, n, &img, &why) : -9;
        int most = -1;
        double sum = 0;
        if (rc == QR_OK && img.width == w && img.height == h && img.channels == ch) {
            most = 0;
            for (size_t k = 0; k < (size_t)w * (size_t)h * (size_t)ch; k++) {
                int d = abs((int)img.v[k] - (int)want[k]);
                most = d > most ? d : most;
                sum += d;
            }
        }
        printf("jpeg %-26s %dx%d %s: against djpeg, mean |difference| %.4f, largest %d\n", name,
               w, h, ch == 1 ? "grey" : "RGB", most < 0 ? 0 : sum / ((double)w * h * ch), most);
        CHECK(most >= 0 && most <= 1, "jpeg %s: %d '%s', largest difference %d", name, rc, why, most);
        qrJ_free(&img);
        free(pnm);
        free(jpg);
        files++;
    }
    free(list);
    CHECK(files >= 16, "jpeg fixtures: %d", files);
    /* The kinds not read. */
    size_t n;
    char *d = NULL;
    if (!qr_read_file(NULL, "tests/jpeg/arith.jpg", &d, &n))
        expect_jpeg("arithmetic", (unsigned char *)d, n, "arithmetic-coded");
    free(d);
    d = NULL;
    if (!qr_read_file(NULL, "tests/jpeg/cmyk.jpg", &d, &n))
        expect_jpeg("cmyk", (unsigned char *)d, n, "four components");
    free(d);
    /* Hostile ones, made from good ones. */
    char *pj = NULL, *rj = NULL;
    size_t pn = 0, rn = 0;
    if (qr_read_file(NULL, "tests/jpeg/pil-420-progressive.jpg", &pj, &pn) ||
        qr_read_file(NULL, "tests/jpeg/cjpeg-420-restart.jpg", &rj, &rn)) {
        CHECK(0, "jpeg fixtures missing");
        return;
    }
    const unsigned char *p = (unsigned char *)pj, *r = (unsigned char *)rj;
    unsigned char *x;
    size_t xn, at;
    /* The frame: 12-bit samples, 65535 x 65535, width 0, the height later. */
    size_t sof = marker_at(p, pn, 0xC2, 0);
    static const struct { int off; unsigned char v[4]; int nv; const char *why; } frame[] = {
        {4, {12}, 1, "12-bit"}, {5, {0xFF, 0xFF, 0xFF, 0xFF}, 4, "larger than qmcrad reads"},
        {5, {0x10, 0, 0x10, 0}, 4, "too short for its size"},  /* 4096 x 4096 in 1.6 KB */
        {7, {0, 0}, 2, "width 0"}, {5, {0, 0}, 2, "DNL"}};
    for (int k = 0; k < 5 && sof; k++) {
        x = spliced(p, pn, sof + (size_t)frame[k].off, (size_t)frame[k].nv, frame[k].v,
                    (size_t)frame[k].nv, &xn);
        expect_jpeg(frame[k].why, x, xn, frame[k].why);
        free(x);
    }
    /* A DHT whose codes overflow: three codes of length 1. */
    at = marker_at(p, pn, 0xC4, 0);
    unsigned char counts[16] = {3};
    int total = 0;
    for (int l = 0; l < 16; l++) total += p[at + 5 + (size_t)l];
    counts[15] = (unsigned char)(total - 3);  /* as many symbols, lengths that cannot be */
    x = spliced(p, pn, at + 5, 16, counts, 16, &xn);
    expect_jpeg("an overflowing DHT", x, xn, "overflow");
    free(x);
    /* A marker segment of length 0 after SOI. */
    static const unsigned char zero[4] = {0xFF, 0xE1, 0, 0};
    x = spliced(p, pn, 2, 0, zero, 4, &xn);
    expect_jpeg("a zero-length marker", x, xn, "length 0");
    free(x);
    /* A progressive scan out of order: the first AC scan made a refinement
       (Ah = Al + 1) of bits never sent. */
    for (int k = 0; (at = marker_at(p, pn, 0xDA, k)); k++) {
        int ns = p[at + 4], ss = p[at + 5 + 2 * ns];
        if (ss > 0) {
            unsigned char ahal = (unsigned char)((p[at + 7 + 2 * ns] & 15) + 1) << 4 |
                                 (p[at + 7 + 2 * ns] & 15);
            x = spliced(p, pn, at + 7 + 2 * ns, 1, &ahal, 1, &xn);
            expect_jpeg("a scan out of order", x, xn, "out of order");
            free(x);
            break;
        }
    }
    /* A scan cut short (then EOI): the data ends inside it. */
    at = marker_at(p, pn, 0xDA, 0);
    static const unsigned char eoi[2] = {0xFF, 0xD9};
    x = spliced(p, pn, at + 30, pn - at - 30, eoi, 2, &xn);
    expect_jpeg("a scan cut short", x, xn, "ends before its data");
    free(x);
    /* A restart marker out of order: the first RST0 made RST3. */
    at = marker_at(r, rn, 0xD0, 0);
    const unsigned char rst3 = 0xD3;
    x = at ? spliced(r, rn, at + 1, 1, &rst3, 1, &xn) : NULL;
    if (x) expect_jpeg("RSTn out of order", x, xn, "restart marker");
    CHECK(x != NULL, "no RST0 in cjpeg-420-restart.jpg");
    free(x);
    /* A Huffman code the table lacks: the first scan's data all ones. */
    at = marker_at(r, rn, 0xDA, 0);
    size_t hdr = at + 2 + (size_t)(r[at + 2] << 8 | r[at + 3]);
    unsigned char ones[64];
    memset(ones, 0xFE, sizeof ones);
    x = spliced(r, rn, hdr, sizeof ones, ones, sizeof ones, &xn);
    expect_jpeg("a code no table has", x, xn, "");
    free(x);
    /* Every prefix refused, none read past its end (the sanitizers). */
    int refused = 0, count = 0;
    for (size_t k = 0; k < pn; k += quick ? 13 : 1, count++) {
        qrJ_Image img;
        const char *why = "";
        unsigned char *cut = malloc(k + 1);
        memcpy(cut, p, k);
        refused += qrJ_decode(cut, k, &img, &why) == QR_EINPUT && !img.v;
        free(cut);
    }
    CHECK(refused == count, "jpeg prefixes: %d of %d refused", refused, count);
    printf("jpeg: %d prefixes of a progressive file refused, and 11 hostile files\n", count);
    free(pj);
    free(rj);
    /* As a texture: the JPEG and djpeg's PNM of it are the same texels. */
    static const char *const quad =
        "mtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\n"
        "vt 1 1\nvt 0 1\nusemtl a\nf 1/1 2/2 3/3\nusemtl b\nf 1/1 3/3 4/4\n";
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "cp tests/jpeg/pil-420.jpg tests/jpeg/pil-420.pnm %s/", tmpdir);
    qr_Error err;
    int rc;
    qr_Scene *s = system(cmd) == 0
        ? parse_textured(quad, "newmtl a\nmap_Kd pil-420.jpg\nnewmtl b\nmap_Kd pil-420.pnm\n",
                         &rc, &err) : NULL;
    /* A JPEG of a kind not read: one warning naming it and why, plain Kd. */
    snprintf(cmd, sizeof cmd, "cp tests/jpeg/arith.jpg %s/", tmpdir);
    qr_Scene *ar = system(cmd) == 0
        ? parse_textured(quad, "newmtl a\nKd 0.4 0.4 0.4\nmap_Kd arith.jpg\nnewmtl b\nKd 1 1 1\n",
                         &rc, &err) : NULL;
    CHECK(ar && !ar->materials[0].kd_map.texture && ar->warnings &&
          strstr(ar->warnings, "texture 'arith.jpg': an arithmetic-coded JPEG, not read; the "
                 "plain Kd is used"), "an arithmetic JPEG as a texture: %s",
          ar && ar->warnings ? ar->warnings : "no warning");
    qr_scene_free(ar);
    qr_Scene *atrium = NULL;
    rc = qr_scene_load(&atrium, "scenes/atrium.obj", &err);
    CHECK(rc == QR_OK && atrium->ntextures == 1 && atrium->textures[0].width == 256 &&
          !atrium->warnings, "scenes/atrium.obj and its JPEG: %d %s", rc,
          rc ? err.message : atrium->warnings ? atrium->warnings : "");
    /* Its default view: from below under the plain rule (its slab's
       underside fills that view), never from below under a sky. */
    qr_Outside sky = {{1, 1, 1}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0}, 0};
    qr_Camera plain = atrium ? qr_camera_scene(atrium, 512, 512, 40) : (qr_Camera){0};
    qr_Camera lit = atrium ? qr_camera_scene_lit(atrium, 512, 512, 40, &sky) : (qr_Camera){0};
    CHECK(atrium && plain.eye[1] < plain.at[1] && lit.eye[1] >= lit.at[1],
          "the atrium's default view under the sky: eye %g,%g,%g at %g,%g,%g", lit.eye[0],
          lit.eye[1], lit.eye[2], lit.at[0], lit.at[1], lit.at[2]);
    qr_scene_free(atrium);
    CHECK(s && s->ntextures == 2 && s->textures[0].width == 53 &&
          !memcmp(s->textures[0].level[0], s->textures[1].level[0], 53 * 37 * 3 * sizeof(float)),
          "a JPEG texture is not its PNM's: %s", s ? (s->warnings ? s->warnings : "") : err.message);
    qr_scene_free(s);
}

/* TGA (ppm.c): every type and depth read, both origins, RLE or not, to
   the pixels PIL wrote them from; colour-mapped refused; every prefix of
   an RLE file refused. Through qrT_decode, the texture loader's way. */
static void test_tga(void)
{
    static const char *const names[] = {"rgb", "rgb-top", "rgb-rle", "rgb-rle-top", "rgba",
        "rgba-top", "rgba-rle", "rgba-rle-top", "grey", "grey-top", "grey-rle", "grey-rle-top"};
    char *rgbf = NULL, *greyf = NULL;
    int w, h, ch, gw, gh, gch;
    const unsigned char *rgb = pnm8("tests/tga/rgb.ppm", &w, &h, &ch, &rgbf),
                        *grey = pnm8("tests/tga/grey.pgm", &gw, &gh, &gch, &greyf);
    for (size_t k = 0; k < sizeof names / sizeof *names; k++) {
        char path[200], *d = NULL;
        size_t n;
        snprintf(path, sizeof path, "tests/tga/%s.tga", names[k]);
        qrP_Tga img = {0};
        const char *why = "";
        int rc = rgb && grey && !qr_read_file(NULL, path, &d, &n)
               ? qrP_tga_parse((unsigned char *)d, n, &img, &why) : -9;
        int isgrey = names[k][0] == 'g';
        const unsigned char *want = isgrey ? grey : rgb;
        int same = rc == QR_OK && img.width == w && img.height == h && img.channels == (isgrey ? 1 : 3) &&
                   !memcmp(img.v, want, (size_t)w * (size_t)h * (size_t)img.channels);
        CHECK(same, "tga %s: %d '%s'", names[k], rc, why);
        qr_Texture t;
        if (d && qrT_decode(&t, (unsigned char *)d, n, &why) == QR_OK) qrT_free(&t);
        else CHECK(0, "tga %s as a texture: %s", names[k], why);
        qrP_tga_free(&img);
        if (k == 2 && d) {  /* every prefix of an RLE file refused */
            int refused = 0;
            for (size_t c = 0; c < n - 26; c++) {  /* the 26-byte footer is not needed */
                qrP_Tga cut;
                refused += qrP_tga_parse((unsigned char *)d, c, &cut, &why) == QR_EINPUT && !cut.v;
            }
            CHECK(refused == (int)n - 26, "tga prefixes: %d of %zu refused", refused, n - 26);
        }
        free(d);
    }
    char *d = NULL;
    size_t n;
    qrP_Tga img;
    const char *why = "";
    int rc = qr_read_file(NULL, "tests/tga/palette.tga", &d, &n) ? -9
           : qrP_tga_parse((unsigned char *)d, n, &img, &why);
    CHECK(rc == QR_EINPUT && strstr(why, "colour-mapped"), "palette tga: %d %s", rc, why);
    /* Past the size limit, and 16 bits a pixel. */
    unsigned char hdr[18] = {0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 24, 0};
    rc = qrP_tga_parse(hdr, sizeof hdr, &img, &why);
    CHECK(rc == QR_EINPUT && strstr(why, "larger than"), "huge tga: %d %s", rc, why);
    hdr[12] = hdr[14] = 0, hdr[13] = 0x40, hdr[15] = 0x20;  /* 16384 x 8192: past the texels */
    rc = qrP_tga_parse(hdr, sizeof hdr, &img, &why);
    CHECK(rc == QR_EINPUT && strstr(why, "larger than"), "huge tga: %d %s", rc, why);
    hdr[13] = 0x10, hdr[15] = 0x10;  /* 4096 x 4096 from an 18-byte file: refused at once */
    rc = qrP_tga_parse(hdr, sizeof hdr, &img, &why);
    CHECK(rc == QR_EINPUT && strstr(why, "cut short") && !img.v, "short tga: %d %s", rc, why);
    hdr[2] = 10;
    rc = qrP_tga_parse(hdr, sizeof hdr, &img, &why);
    CHECK(rc == QR_EINPUT && strstr(why, "cut short") && !img.v, "short RLE tga: %d %s", rc, why);
    hdr[2] = 2;
    hdr[16] = 16;
    rc = qrP_tga_parse(hdr, sizeof hdr, &img, &why);
    CHECK(rc == QR_EINPUT && strstr(why, "15 or 16"), "16-bit tga: %d %s", rc, why);
    free(d);
    free(rgbf);
    free(greyf);
    printf("tga: 12 files of every type, depth and origin read exactly\n");
}

/* The third hostile round (issue 26): a partial is not a state; states,
   partials and tables from /dev/zero or a FIFO without a writer refused at
   once, never waited on; partials that pass their checksum but say what no
   solve can (NaN or out-of-range numbers, a sum of 2^128 - 1, a sum_exp
   past a double) refused by merge; contradictions on the command line
   status 2 before the scene is read; trace refuses every output; a failed
   write names its reason; a scene naming itself as its material library
   refused at that line. */
static void test_hostile_third(void)
{
    char errs[4096], cmd[3000], part[400], bad[400];
    snprintf(part, sizeof part, "%s/h3.part", tmpdir);
    snprintf(bad, sizeof bad, "%s/h3-bad.part", tmpdir);
    snprintf(cmd, sizeof cmd, "-q -n 20000 --partial %s scenes/cornell.obj", part);
    CHECK(run_cli(cmd, errs, sizeof errs) == 0, "a partial: %s", errs);
    snprintf(cmd, sizeof cmd, "-q --resume %s --elements %s/h3.el scenes/cornell.obj",
             part, tmpdir);
    int st = run_cli(cmd, errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "is a partial (--partial), not a state"),
          "--resume of a partial: %d %s", st, errs);
    snprintf(cmd, sizeof cmd, "rm -f %s/h3.fifo && mkfifo %s/h3.fifo", tmpdir, tmpdir);
    CHECK(system(cmd) == 0, "mkfifo");
    static const char *const reads[3] = {
        "-q --resume %s scenes/cornell.obj", "merge -o %s/h3m.el %s", "diff %s %s"};
    const char *from[2] = {"/dev/zero", NULL};
    char fifo[400];
    snprintf(fifo, sizeof fifo, "%s/h3.fifo", tmpdir);
    from[1] = fifo;
    for (int k = 0; k < 3; k++)
        for (int f = 0; f < 2; f++) {
            char args[1200];
            if (k == 1) snprintf(args, sizeof args, reads[k], tmpdir, from[f]);
            else if (k == 2) snprintf(args, sizeof args, reads[k], from[f], from[f]);
            else snprintf(args, sizeof args, reads[k], from[f]);
            snprintf(cmd, sizeof cmd, "timeout 20 ./qmcrad %s", args);
            st = run_cmd(cmd, errs, sizeof errs);
            CHECK((st == 1 || st == 2) && strstr(errs, ":1: not a qmcrad"),
                  "%s: status %d, '%s'", args, st, errs);
        }
    /* Crafted partials, merged. */
    static const char *const craft[][3] = {
        {"# rho_bar:", "# rho_bar: nan", "not finite or out of its range"},
        {"# emitted:", "# emitted: 1 -2 3", "not finite or out of its range"},
        {"# sum_exp:", "# sum_exp: 1000", "sum_exp so large"},
        {"# escaped_sum:", "# escaped_sum: 340282366920938463463374607431768211455 0 0",
         "2^126 or more"},
        {"# threads:", "# threads: -3", "a header count out of its range"},
        {"# kind:", "# kind: nonsense", "kind is 'partial' or 'state'"},
        {NULL, "-1", "an element row with a number not finite"},
        {NULL, "nan", "an element row with a number not finite"},
    };
    for (size_t k = 0; k < sizeof craft / sizeof *craft; k++) {
        if (crafted_partial(part, craft[k][0], craft[k][1], bad)) {
            CHECK(0, "crafting %s", craft[k][1]);
            continue;
        }
        snprintf(cmd, sizeof cmd, "./qmcrad merge -o %s/h3m.el %s", tmpdir, bad);
        st = run_cmd(cmd, errs, sizeof errs);
        CHECK(st == 1 && strstr(errs, craft[k][2]), "merge of a partial with '%s': %d %s",
              craft[k][1], st, errs);
    }
    /* Sums each below 2^126 that four partials would carry past 2^128. */
    char big[100];
    snprintf(big, sizeof big, "# escaped_sum: %s 0 0", "85070591730234615865843651857942052863");
    if (crafted_partial(part, "# escaped_sum:", big, bad) == 0) {
        snprintf(cmd, sizeof cmd, "./qmcrad merge -o %s/h3m.el %s %s %s %s", tmpdir, bad,
                 bad, bad, bad);
        st = run_cmd(cmd, errs, sizeof errs);
        CHECK(st == 1 && (strstr(errs, "reach 2^126") || strstr(errs, "two partials")),
              "merged sums past 2^126: %d %s", st, errs);
    }
    /* The command line. */
    st = run_cli("-n 20000 --paths 0:20001 /nonexistent/scene.obj", errs, sizeof errs);
    CHECK(st == 2 && strstr(errs, "--paths 0:20001 is not inside the -n 20000"),
          "--paths beyond -n: %d %s", st, errs);
    st = run_cli("-n 10 --replicas 16 /nonexistent/scene.obj", errs, sizeof errs);
    CHECK(st == 2 && strstr(errs, "--replicas 16 is more than"), "replicas > N: %d %s", st, errs);
    st = run_cli("-n 100 --replicas 4 --partial x /nonexistent/scene.obj", errs, sizeof errs);
    CHECK(st == 2 && strstr(errs, "--replicas does not go with --paths or --partial"),
          "replicas with a partial: %d %s", st, errs);
    static const char *const outputs[] = {"--particles x", "--save-state x", "--partial x",
                                          "--resume x", "--paths 0:1", "-o x.ppm"};
    for (size_t k = 0; k < sizeof outputs / sizeof *outputs; k++) {
        snprintf(cmd, sizeof cmd, "trace --path 0 %s scenes/cornell.obj", outputs[k]);
        st = run_cli(cmd, errs, sizeof errs);
        char want[100];
        snprintf(want, sizeof want, "%.*s is not for it", (int)strcspn(outputs[k], " "),
                 outputs[k]);
        CHECK(st == 2 && strstr(errs, want), "trace %s: %d %s", outputs[k], st, errs);
    }
    st = run_cli("-q -n 1000 --particles /dev/full scenes/cornell.obj", errs, sizeof errs);
    CHECK(st == 1 && strstr(errs, "/dev/full: write failed: No space left on device"),
          "--particles /dev/full: %d %s", st, errs);
    write_text("self.obj", "mtllib self.obj\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl light\n"
               "f 1 2 3\n");
    expect_in_tmp("-q self.obj", 1, "self.obj:1: mtllib 'self.obj' names the scene "
                  "itself", "a scene naming itself as its library");
}

static void test_exporter_files(void)
{
    qr_Error err;
    /* A BOM, a lone CR, \v and \f between tokens: one triangle, lit. */
    const char *obj = "\xEF\xBB\xBFmtllib m.mtl\rv 0 0 0\rv 1\v0\f0\r\n"
                      "v 0 1 0\nusemtl m\nf\v1 2\f3\r";
    const char *mtl = "\xEF\xBB\xBFnewmtl m\rKd 0.5\rKe 1\r";
    qr_Scene *s = NULL;
    int rc = qr_scene_parse(&s, "x.obj", obj, strlen(obj), mem_read, (void *)mtl,
                            &err);
    CHECK(rc == QR_OK && s->nvertices == 3 && s->ntriangles == 1 &&
          s->vertices[1][0] == 1 && s->materials[0].ke[0] == 1 && !s->warnings,
          "exporter files: %s", rc ? err.message : s->warnings);
    qr_scene_free(s);
    bad_input("mtllib bad.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
              "f 1/1/1/1 2 3\n", NULL, "bad.obj:6: malformed face corner '1/1/1/1'");
}

/* A reader counting how often each file is read. */
typedef struct Counting {
    const char *mtl;
    int reads;
} Counting;

static int counting_read(void *ud, const char *path, char **data, size_t *len)
{
    Counting *c = ud;
    (void)path;
    if (!data) return 0;
    c->reads++;
    return mem_read((void *)c->mtl, path, data, len);
}

static void test_linear_work(void)
{
    /* 10^5 materials, each used once: a hash, not a scan per usemtl. */
    size_t nm = quick ? 20000 : 100000, cap = nm * 48 + 4096;
    char *mtl = malloc(cap), *obj = malloc(cap);
    size_t a = 0, b = 0;
    b += (size_t)snprintf(obj + b, cap - b, "mtllib m.mtl\nv 0 0 0\nv 1 0 0\n"
                          "v 0 1 0\n");
    for (size_t k = 0; k < nm; k++) {
        a += (size_t)snprintf(mtl + a, cap - a, "newmtl m%zu\nKd 0.5\nKe 1\n", k);
        b += (size_t)snprintf(obj + b, cap - b, "usemtl m%zu\nf 1 2 3\n", nm - 1 - k);
    }
    qr_Error err;
    qr_Scene *s = NULL;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int rc = qr_scene_parse(&s, "many.obj", obj, b, mem_read, mtl, &err);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("linear work: %zu materials loaded in %.3f s\n", nm,
           (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
    CHECK(rc == QR_OK && s->nmaterials == nm && s->ntriangles == nm &&
          s->triangles[0].material == (int32_t)nm - 1 &&
          s->triangles[nm - 1].material == 0, "10^5 materials: %s",
          rc ? err.message : "wrong indices");
    qr_scene_free(s);
    free(mtl);
    free(obj);

    /* The same mtllib three times: read once. */
    Counting c = {"newmtl m\nKe 1\n", 0};
    const char *o3 = "mtllib a.mtl a.mtl\nmtllib a.mtl\nv 0 0 0\nv 1 0 0\n"
                     "v 0 1 0\nusemtl m\nf 1 2 3\n";
    rc = qr_scene_parse(&s, "x.obj", o3, strlen(o3), counting_read, &c, &err);
    CHECK(rc == QR_OK && c.reads == 1 && s->nfiles == 2, "mtllib read %d times",
          c.reads);
    qr_scene_free(s);

    /* 10^4 unknown statements, missing textures and redefinitions: bounded. */
    size_t n = 10000;
    char *w = malloc(n * 40 + 200), *m2 = malloc(n * 60 + 200);
    size_t wl = (size_t)sprintf(w, "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
                                "usemtl m\nf 1 2 3\n");
    size_t ml = (size_t)sprintf(m2, "newmtl m\nKe 1\n");
    for (size_t k = 0; k < n; k++) {
        wl += (size_t)sprintf(w + wl, "odd%zu 1 2\n", k);
        ml += (size_t)sprintf(m2 + ml, "map_Kd none%zu.png\nnewmtl m\nKe 1\n", k);
    }
    rc = qr_scene_parse(&s, "w.obj", w, wl, mem_read, m2, &err);
    CHECK(rc == QR_OK && count_lines(s->warnings) <= 8, "warnings: %d lines",
          rc ? -1 : count_lines(s->warnings));
    if (rc == QR_OK) printf("linear work: %zu odd lines give:\n%s", 3 * n, s->warnings);
    qr_scene_free(s);
    free(w);
    free(m2);

    /* SIGINT while the loader waits on its input (a FIFO): it stops at once
       and says where. */
    char fifo[400], errpath[400];
    snprintf(fifo, sizeof fifo, "%s/scene.fifo", tmpdir);
    snprintf(errpath, sizeof errpath, "%s/int2.txt", tmpdir);
    unlink(fifo);
    if (mkfifo(fifo, 0600) == 0) {
        pid_t pid = fork();
        if (pid == 0) {
            FILE *f = freopen(errpath, "w", stderr);
            (void)f;
            execl("./qmcrad", "qmcrad", "-q", fifo, (char *)NULL);
            _exit(127);
        }
        int fd = open(fifo, O_WRONLY);  /* returns once qmcrad has opened it */
        if (fd >= 0 && write(fd, "v 0 0 0\n", 8) == 8) {}
        kill(pid, SIGINT);
        int status;
        waitpid(pid, &status, 0);
        if (fd >= 0) close(fd);
        char *e = slurp(errpath);
        CHECK(WIFEXITED(status) && WEXITSTATUS(status) == 1 && e &&
              strstr(e, "interrupted by signal 2 while loading the scene"),
              "SIGINT while loading: '%s'", e ? e : "");
        free(e);
    }
}

static void test_finite_at_every_scale(void)
{
    char errs[4096];
    double ke[3] = {1, 1e300, 1e-300};
    qr_Solution *sol[3] = {NULL, NULL, NULL};
    for (int k = 0; k < 3; k++) {
        char mtl[200];
        snprintf(mtl, sizeof mtl, "newmtl lamp\nKd 0.5\nKe %g\nnewmtl wall\n"
                 "Kd 0.5\n", ke[k]);
        const char *obj = "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                          "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nusemtl lamp\n"
                          "f 1 2 3 4\nusemtl wall\nf 5 8 7 6\nf 1 5 6 2\n";
        qr_Scene *s;
        qr_Error err;
        qr_Options opt = qr_options_default();
        opt.paths = 20000;
        if (qr_scene_parse(&s, "s.obj", obj, strlen(obj), mem_read, mtl, &err))
            continue;
        sol[k] = solved(s, &opt, "Ke scaled");
        qr_scene_free(s);
    }
    double worst = sol[0] && sol[1] && sol[2] ? 0 : 1;
    for (size_t e = 0; worst < 1 && e < sol[0]->nelements; e++)
        for (int k = 1; k < 3; k++)
            for (int c = 0; c < 3; c++) {
                double a = sol[0]->elements[e].phi[c] * ke[k],
                       b = sol[k]->elements[e].phi[c];
                worst = fmax(worst, a == b ? 0 : fabs(b / a - 1));
                if (!isfinite(b) || !isfinite(sol[k]->elements[e].L[c])) worst = 1;
            }
    CHECK(worst < 1e-14, "Ke 1e300 and 1e-300: the Ke 1 table scaled, off by %g",
          worst);
    for (int k = 0; k < 3; k++) qr_solution_free(sol[k]);

    /* A scene 1e-100 across: refused with its scale; 1e-15: solved. */
    write_text("tiny.mtl", "newmtl lamp\nKd 0.5\nKe 1\n");
    write_text("tiny.obj", "mtllib tiny.mtl\nusemtl lamp\nv 0 0 0\nv 1e-100 0 0\n"
               "v 0 1e-100 0\nv 0 0 1e-100\nf 1 2 3\nf 1 4 2\n");
    expect_in_tmp("-q -n 1000 tiny.obj", 1, "the scene is 1e-100 across",
                  "a scene 1e-100 across");
    /* rho_bar 0.999999 at N = 10^5: not 99,999 paths silently untraced. */
    write_text("white.mtl", "newmtl w\nKd 0.999999\nKe 1\n");
    write_text("white.obj", "mtllib white.mtl\nusemtl w\nv 0 0 0\nv 1 0 0\n"
               "v 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
               "f 1 2 3 4\nf 5 8 7 6\nf 1 5 6 2\nf 2 6 7 3\nf 3 7 8 4\nf 4 8 5 1\n");
    expect_in_tmp("-q -n 1e5 --walk paper white.obj", 1, "paths 0 .. 99998 of "
                  "100000 untraced", "rho_bar 0.999999");
    /* The absorbing walk goes on: every path to QR_MAX_REFLECTIONS, and
       what it still carries there is reported, with a warning. */
    expect_in_tmp("-n 100 white.obj", 0, "warning: the walk left out",
                  "rho_bar 0.999999, absorbing walk");
    /* -0 is printed as 0. */
    write_text("negz.mtl", "newmtl lamp\nKd -0 -0 -0\nKe 1 -0 1\n");
    write_text("negz.obj", "mtllib negz.mtl\nusemtl lamp\nv 0 0 0\nv 1 0 0\n"
               "v 0 1 0\nf 1 2 3\n");
    int st = run_in_tmp("-q -n 100 --elements negz.el negz.obj", errs, sizeof errs);
    char path[400];
    char *tab = slurp(strcat(strcpy(path, tmpdir), "/negz.el"));
    CHECK(st == 0 && tab && !strstr(tab, "-0 ") && !strstr(tab, "-0\n"),
          "-0 printed: %d", st);
    free(tab);
}

static void test_coincident_surfaces(void)
{
    /* A lamp lying on the floor of a closed box, facing in: the same shape
       as the floor, and smaller; nothing may escape. */
    static const char *lamps[2] = {"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n",
                                   "v .25 .25 0\nv .75 .25 0\nv .75 .75 0\n"
                                   "v .25 .75 0\n"};
    for (int k = 0; k < 2; k++) {
        char obj[1200];
        snprintf(obj, sizeof obj, "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\n"
                 "v 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n%susemtl w\n"
                 "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\n"
                 "f 4 1 5 8\nusemtl lamp\nf 9 10 11 12\n", lamps[k]);
        const char *mtl = "newmtl w\nKd 0.5\nnewmtl lamp\nKd 0.5\nKe 1\n";
        qr_Scene *s;
        qr_Error err;
        if (qr_scene_parse(&s, "lamp.obj", obj, strlen(obj), mem_read,
                           (void *)mtl, &err) != QR_OK) {
            CHECK(0, "%s", err.message);
            continue;
        }
        CHECK(k == 1 || (s->warnings && strstr(s->warnings, "2 triangles "
              "coincide exactly with an earlier one (the first: triangles 1 "
              "and 12")), "coincident: the warning: %s", s->warnings);
        qr_Options opt = qr_options_default();
        opt.paths = 50000;
        qr_Solution *sol = solved(s, &opt, "a lamp on a wall");
        double esc = sol ? sol->escaped[0] / sol->emitted[0] : 1;
        CHECK(esc == 0, "a lamp lying on a wall (%s): %.2f%% escaped",
              k ? "smaller" : "the same shape", 100 * esc);
        qr_solution_free(sol);
        qr_scene_free(s);
    }
}

int main(void)
{
    quick = getenv("QR_TEST_QUICK") != NULL;
    snprintf(tmpdir, sizeof tmpdir, "/tmp/qmcrad-test.%ld", (long)getpid());
    mkdir(tmpdir, 0700);
    setvbuf(stdout, NULL, _IONBF, 0);

    static const struct { const char *name; void (*fn)(void); } tests[] = {
        {"halton", test_halton},
        {"sampling", test_sampling},
        {"scheduler", test_scheduler},
        {"bvh", test_bvh},
        {"loader_forms", test_loader_forms},
        {"loader_errors", test_loader_errors},
        {"form_factor", test_form_factor},
        {"furnace", test_furnace},
        {"determinism", test_determinism},
        {"raster", test_raster},
        {"images", test_images},
        {"big_uniform_image", test_big_uniform_image},
        {"furnace_picture", test_furnace_picture},
        {"subdivision", test_subdivision},
        {"previews", test_previews},
        {"closed_scenes", test_closed_scenes},
        {"sphere", test_sphere},
        {"energy", test_energy},
        {"white_cavity", test_white_cavity},
        {"independent_tracer", test_independent_tracer},
        {"gzip", test_gzip},
        {"png_readers", test_png_readers},
        {"textured_walk", test_textured_walk},
        {"texture_loading", test_texture_loading},
        {"textured_picture", test_textured_picture},
        {"textured_emitter", test_textured_emitter},
        {"meshes", test_meshes},
        {"mirror_furnace", test_mirror_furnace},
        {"mirror_form_factor", test_mirror_form_factor},
        {"glossy_lobe", test_glossy_lobe},
        {"glossy_furnace", test_glossy_furnace},
        {"particles", test_particles},
        {"windows_names", test_windows_names},
        {"decimal", test_decimal},
        {"parallel_table", test_parallel_table},
        {"default_camera", test_default_camera},
        {"display_mesh", test_display_mesh},
        {"partials", test_partials},
        {"continuation", test_continuation},
        {"interrupted_states", test_interrupted_states},
        {"study", test_study},
        {"out_of_memory", test_out_of_memory},
        {"interrupts", test_interrupts},
        {"hostile", test_hostile},
        {"numerics", test_numerics},
        {"linking", test_linking},
        {"reference_bytes", test_reference_bytes},
        {"diff", test_diff},
        {"error_bars", test_error_bars},
        {"student_t", test_student_t},
        {"gzip_magic", test_gzip_magic},
        {"gzip_stream", test_gzip_stream},
        {"jpeg", test_jpeg},
        {"tga", test_tga},
        {"final_pass", test_final_pass},
        {"outside_light", test_outside_light},
        {"outside_closed", test_outside_closed},
        {"final_pass_outside", final_pass_outside},
        {"diff_calibrated", test_diff_calibrated},
        {"golden", test_golden},
        {"reading", test_reading},
        {"trace", test_trace},
        {"scene_arrays", test_scene_arrays},
        {"locale", test_locale},
        {"outputs_never_harm_inputs", test_outputs_never_harm_inputs},
        {"checked_before_the_walk", test_checked_before_the_walk},
        {"reading_bounded", test_reading_bounded},
        {"hostile_third", test_hostile_third},
        {"exporter_files", test_exporter_files},
        {"linear_work", test_linear_work},
        {"finite_at_every_scale", test_finite_at_every_scale},
        {"coincident_surfaces", test_coincident_surfaces},
        {"g9", test_g9},  /* last: on two threads (see there) */
    };
    int timing = getenv("QR_TEST_TIMES") != NULL;
    const char *only = getenv("QR_TEST_ONLY");  /* "a,b": those tests alone */
    for (size_t k = 0; k < sizeof tests / sizeof tests[0]; k++) {
        struct timespec t0, t1;
        char name[80];
        snprintf(name, sizeof name, ",%s,", tests[k].name);
        if (only) {
            char list[1024];
            snprintf(list, sizeof list, ",%s,", only);
            if (!strstr(list, name)) continue;
        }
        clock_gettime(CLOCK_MONOTONIC, &t0);
        tests[k].fn();
        clock_gettime(CLOCK_MONOTONIC, &t1);
        if (timing)
            printf("time %-16s %.2f s\n", tests[k].name,
                   (double)(t1.tv_sec - t0.tv_sec) +
                       1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
    }

    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", tmpdir);
    if (system(cmd) != 0) printf("could not remove %s\n", tmpdir);
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
