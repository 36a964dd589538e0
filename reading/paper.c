/* reading/paper.c - the reading edition: A. Keller, "Quasi-Monte Carlo
   Radiosity" (Rendering Techniques '96, [Kel96]) and nothing else, to be
   read top to bottom beside docs/ALGORITHM.md. It compiles alone,

       cc -std=c11 -O2 reading/paper.c -lm -o reading/paper
       reading/paper -n 1e5 scenes/cornell.obj > paper.elements
   (--trace A:B: paths A .. B-1 step by step instead) and computes what `qmcrad -n N --seq halton --walk paper --no-specular
   --max-edge 0` computes: the same element table to 1e-9 (make test), and
   path by path the same events, bit for bit. Where qmcrad's rules refine
   the paper's plain statement, this file follows qmcrad, so that the check
   is exact; each such place says "qmcrad:" in one line. Its shortcuts:
   every triangle is tested for every ray (qmcrad has a BVH), and powers are
   summed in doubles (qmcrad sums 128-bit integers, docs/NUMERICS.md). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846
#define MAXD 4096                 /* Halton dimensions: path 0 has the most */

typedef struct { char name[256]; double kd[3], ke[3]; } Material;
typedef struct { int v[3], m; double area, n[3]; } Triangle;

static double (*vert)[3];
static Triangle *tri;
static Material *mat;
static int nv, nt, nm;                     /* vertices, triangles, materials */
static double (*phi)[3];                   /* the power arriving, per triangle */
static uint64_t N;                         /* paths */
static int trace_out;                      /* --trace: every step as qmcrad trace prints it */

static void die(const char *file, int line, const char *what)
{
    fprintf(stderr, "%s:%d: %s\n", file, line, what);
    exit(1);
}

static void *grow(void *p, int n, size_t size)  /* room for n + 1: doubled at powers of 2 */
{
    if (!(n & (n - 1)) && !(p = realloc(p, 2 * (size_t)(n ? n : 1) * size)))
        die("paper", 0, "out of memory");
    return p;
}

/* ---- The scene: OBJ (v, f, usemtl, mtllib) and MTL (newmtl, Kd, Ke) -------- */

/* One reader for both: their keywords differ. A face's corners are "i",
   "i/t", "i//n" or "i/t/n" (negative: from the end); polygons are fanned
   (v0, v1, v2), (v0, v2, v3), ... as qmcrad does; mtllib names a file
   beside the scene. */
static void read_scene(const char *path)
{
    FILE *f = fopen(path, "r");
    char line[65536], word[4096], lib[8200];
    static int m = -1;  /* usemtl's */
    if (!f) die(path, 0, "cannot read it");
    for (int ln = 1; fgets(line, sizeof line, f); ln++) {
        double x[3], *k;
        if (sscanf(line, "v %lf %lf %lf", &x[0], &x[1], &x[2]) == 3) {
            vert = grow(vert, nv, sizeof *vert);
            memcpy(vert[nv++], x, sizeof x);
        } else if (sscanf(line, "newmtl %255s", word) == 1) {
            mat = grow(mat, nm, sizeof *mat);
            memset(&mat[nm], 0, sizeof *mat), strcpy(mat[nm++].name, word);
        } else if (nm && line[0] == 'K' && (line[1] == 'd' || line[1] == 'e')) {
            k = line[1] == 'd' ? mat[nm - 1].kd : mat[nm - 1].ke;
            if (sscanf(line + 2, "%lf %lf %lf", &k[0], &k[1], &k[2]) != 3) die(path, ln, "bad K");
        } else if (sscanf(line, "mtllib %4095s", word) == 1) {
            const char *slash = strrchr(path, '/');
            snprintf(lib, sizeof lib, "%.*s%s", slash ? (int)(slash - path) + 1 : 0, path, word);
            read_scene(lib);
        } else if (sscanf(line, "usemtl %4095s", word) == 1) {
            for (m = 0; m < nm && strcmp(mat[m].name, word); m++) {}
            if (m == nm) die(path, ln, "unknown material");
        } else if (line[0] == 'f' && line[1] == ' ') {
            int c[64], n = 0, used;
            for (char *p = line + 1; n < 64 && sscanf(p, " %d%n", &c[n], &used) == 1; n++) {
                for (p += used; *p && *p != ' ' && *p != '\t' && *p != '\n'; p++) {}  /* /t/n */
                c[n] = c[n] > 0 ? c[n] - 1 : nv + c[n];
                if (c[n] < 0 || c[n] >= nv) die(path, ln, "a vertex index out of range");
            }
            if (n < 3 || m < 0) die(path, ln, "a face needs 3 corners and a material");
            for (int i = 1; i + 1 < n; i++) {
                tri = grow(tri, nt, sizeof *tri);
                tri[nt++] = (Triangle){{c[0], c[i], c[i + 1]}, m, 0, {0}};
            }
        }
    }
    fclose(f);
}

/* ---- The Halton sequence (ALGORITHM.md sections 3 and 5) -------------------- */

/* Dimension d's base is the d-th prime b. The first K digits of phi_b(i),
   K the most with b^K <= 2^53, read backwards are an integer r, and
   phi_b(i) = r / b^K: one correctly rounded division (qmcrad: halton.c). */
static uint32_t base[MAXD];
static int K[MAXD];
static uint64_t bK[MAXD];                  /* b^K */

static void halton_init(int dims)
{
    for (uint32_t c = 2, d = 0; (int)d < dims; c++) {
        int prime = 1;
        for (uint32_t k = 0; k < d && base[k] * base[k] <= c; k++) prime &= c % base[k] != 0;
        if (!prime) continue;
        for (base[d] = c, K[d] = 0, bK[d] = 1; (double)bK[d] * c <= 0x1p53; K[d]++) bK[d] *= c;
        d++;
    }
}

/* The radical inverse phi_b(i) directly from the digits of i. */
static double radical_inverse(int d, uint64_t i)
{
    uint64_t r = 0, place = bK[d];
    for (int k = 0; k < K[d]; k++, i /= base[d]) r += (i % base[d]) * (place /= base[d]);
    return (double)r / (double)bK[d];
}

/* [HW64]: from i to i + 1, the lowest digits that are b - 1 roll over to
   0 and the next goes up by one; in r, digit k is worth b^(K-1-k). */
typedef struct { uint16_t dig[MAXD][64]; uint64_t r[MAXD]; int dims; } Stepper;

static void step(Stepper *h, double *v)
{
    for (int d = 0; d < h->dims; d++) {
        uint64_t b = base[d], place = bK[d] / b;
        int k = 0;
        for (; h->dig[d][k] == b - 1; k++, place /= b) h->dig[d][k] = 0, h->r[d] -= (b - 1) * place;
        h->dig[d][k]++, h->r[d] += place;
        v[d] = (double)h->r[d] / (double)bK[d];
    }
}

/* ---- Scene quantities (ALGORITHM.md section 2) ------------------------------ */

static double rho_bar, total_power, *cdf, (*w0)[3], coplanar_t, coplanar_d;
static int *emitter, nemit;

static double mean3(const double v[3]) { return (v[0] + v[1] + v[2]) / 3; }

static void scene_quantities(void)
{
    double area = 0, reflected = 0, big = 0;
    cdf = malloc((size_t)nt * sizeof *cdf), w0 = malloc((size_t)nt * sizeof *w0);
    emitter = malloc((size_t)nt * sizeof *emitter);
    for (int i = 0; i < nt; i++) {
        Triangle *t = &tri[i];
        const double *a = vert[t->v[0]], *b = vert[t->v[1]], *c = vert[t->v[2]];
        const double *ke = mat[t->m].ke;
        double e1[3], e2[3], *n = t->n;
        for (int k = 0; k < 3; k++) e1[k] = b[k] - a[k], e2[k] = c[k] - a[k];
        for (int k = 0; k < 3; k++)  /* the normal: e1 x e2 */
            n[k] = e1[(k + 1) % 3] * e2[(k + 2) % 3] - e1[(k + 2) % 3] * e2[(k + 1) % 3];
        double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (int k = 0; k < 3; k++) n[k] = len > 0 ? n[k] / len : 0;
        area += t->area = len / 2;
        reflected += t->area * mean3(mat[t->m].kd);       /* rho_bar, area-weighted */
        for (int k = 0; k < 9 && t->area > 0; k++)       /* qmcrad: the scene's size */
            big = fmax(big, fabs(vert[t->v[k / 3]][k % 3]));
        if (t->area > 0 && mean3(ke) > 0)                /* P(k) = sum |A| s(Le) */
            total_power += t->area * mean3(ke), emitter[nemit] = i, cdf[nemit++] = total_power;
    }
    if (!nemit) die("paper", 0, "the scene has no light");
    rho_bar = reflected / area;
    for (int k = 0; k < nemit; k++) {
        const double *le = mat[tri[emitter[k]].m].ke;
        cdf[k] /= total_power;
        for (int c = 0; c < 3; c++)  /* N w_0 = P_k / p_k */
            w0[k][c] = PI * total_power * le[c] / mean3(le);
    }
    cdf[nemit - 1] = 1;
    coplanar_t = ldexp(big, -12), coplanar_d = ldexp(big, -40);  /* qmcrad: in_plane_of */
}

/* ---- The scheduler of 3.1 (ALGORITHM.md section 4) --------------------------- */

static struct { uint64_t begin, end; } range[MAXD / 2];   /* j's paths */
static int depths;
static uint64_t untraced;

/* start = N; while floor(rho_bar start) < floor(start): paths floor(rho_bar
   start) .. floor(start) - 1 make j reflections; start *= rho_bar, j++. */
static void schedule(uint64_t n)
{
    double start = (double)n;
    for (uint64_t end;;) {
        end = untraced = (uint64_t)start;   /* qmcrad: paths 0 .. end-1 are never traced */
        start *= rho_bar;
        if ((uint64_t)start >= end) break;
        if (depths == MAXD / 2 - 2) die("paper", 0, "rho_bar too close to 1");
        range[depths].begin = (uint64_t)start, range[depths++].end = end;
    }
}

/* ---- Sampling (ALGORITHM.md section 3) -------------------------------------- */

/* cos(2 pi v), sin(2 pi v) (qmcrad: its own Taylor series in quarter turns,
   walk.c's turn, not libm's cos and sin, whose rounding varies). */
static void turn(double v, double *c, double *s)
{
    static const double sc[4] = {1, -1, -1, 1}, ss[4] = {1, 1, -1, -1};
    double w = 4 * v;
    int q = (int)(w + 0.5);
    double t = (w - q) * (PI / 2), x = t * t, x2 = x * x, x4 = x2 * x2;
    double ct = (1 - x * 0.5) + x2 * (1.0 / 24 - x * (1.0 / 720)) +
                x4 * ((1.0 / 40320 - x * (1.0 / 3628800)) +
                      x2 * (1.0 / 479001600 - x * (1.0 / 87178291200))) +
                x4 * x4 * (1.0 / 20922789888000);
    double st = t * ((1 - x * (1.0 / 6)) + x2 * (1.0 / 120 - x * (1.0 / 5040)) +
                     x4 * ((1.0 / 362880 - x * (1.0 / 39916800)) +
                           x2 * (1.0 / 6227020800 - x * (1.0 / 1307674368000))));
    double cs[2] = {ct, st};
    q &= 3;
    *c = sc[q] * cs[q & 1], *s = ss[q] * cs[(q & 1) ^ 1];
}

/* A cosine-distributed direction about n: theta = asin(sqrt(u)), phi = 2 pi
   v, in the orthonormal frame (t, b, n) of Duff et al. 2017 (qmcrad). */
static void cosine_dir(const double n[3], double u, double v, double d[3])
{
    double r = sqrt(u), c, s, l[3], sign = copysign(1.0, n[2]);
    turn(v, &c, &s);
    l[0] = c * r, l[1] = s * r, l[2] = sqrt(1 - u);
    double a = -1 / (sign + n[2]), e = n[0] * n[1] * a;
    double t[3] = {1 + sign * n[0] * n[0] * a, sign * e, -sign * n[0]};
    double b[3] = {e, sign + n[1] * n[1] * a, -n[1]};
    for (int k = 0; k < 3; k++) d[k] = l[0] * t[k] + l[1] * b[k] + l[2] * n[k];
}

/* The point of triangle i at barycentric (b1, b2), moved 1e-7 of the way
   toward the centroid (qmcrad: Halton's points lie on edges and vertices,
   and a ray from a room's corner would leak). */
static void point_on(int i, double b1, double b2, double x[3])
{
    const double shrink = 1 - 3e-7;
    b1 = 1e-7 + shrink * b1, b2 = 1e-7 + shrink * b2;
    const double *a = vert[tri[i].v[0]], *b = vert[tri[i].v[1]], *c = vert[tri[i].v[2]];
    for (int k = 0; k < 3; k++) x[k] = (1 - b1 - b2) * a[k] + b1 * b[k] + b2 * c[k];
}

/* ---- The ray caster h(x, w) of (3.2) ------------------------------------------ */

typedef struct { double t, b1, b2; int tri; } Hit;

/* The nearest triangle but skip hit at t > tmin: the watertight test of
   Woop, Benthin and Wald (2013) on every triangle, the ray sheared to run
   along its largest axis; ties of t go to the least index (qmcrad). */
static int cast(const double o[3], const double d[3], double tmin, int skip, Hit *h)
{
    int kz = 0;
    for (int k = 1; k < 3; k++) if (fabs(d[k]) > fabs(d[kz])) kz = k;
    int kx = (kz + 1) % 3, ky = (kz + 2) % 3;
    if (d[kz] < 0) { int s = kx; kx = ky; ky = s; }
    double sx = d[kx] / d[kz], sy = d[ky] / d[kz], sz = 1 / d[kz];
    *h = (Hit){INFINITY, 0, 0, -1};
    for (int i = 0; i < nt; i++) {
        if (i == skip || tri[i].area == 0) continue;
        double a[3], b[3], c[3];
        for (int k = 0; k < 3; k++)
            a[k] = vert[tri[i].v[0]][k] - o[k], b[k] = vert[tri[i].v[1]][k] - o[k],
            c[k] = vert[tri[i].v[2]][k] - o[k];
        double ax = a[kx] - sx * a[kz], ay = a[ky] - sy * a[kz];
        double bx = b[kx] - sx * b[kz], by = b[ky] - sy * b[kz];
        double cx = c[kx] - sx * c[kz], cy = c[ky] - sy * c[kz];
        double u = cx * by - cy * bx, v = ax * cy - ay * cx, w = bx * ay - by * ax;
        if ((u < 0 || v < 0 || w < 0) && (u > 0 || v > 0 || w > 0)) continue;
        double det = u + v + w, t = (u * sz * a[kz] + v * sz * b[kz] + w * sz * c[kz]) / det;
        if (det == 0) continue;
        if (!(t > tmin && (t < h->t || (t == h->t && i < h->tri)))) continue;
        *h = (Hit){t, v / det, w / det, i};
    }
    return h->tri >= 0;
}

/* qmcrad: a hit in the plane of the triangle a the ray leaves is rounding. */
static int in_plane(int a, int b, const double x[3])
{
    const double *na = tri[a].n, *nb = tri[b].n, *p = vert[tri[b].v[0]];
    if (!(fabs(na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2]) > 1 - 1e-9)) return 0;
    double dist = nb[0] * (x[0] - p[0]) + nb[1] * (x[1] - p[1]) + nb[2] * (x[2] - p[2]);
    return fabs(dist) <= coplanar_d;
}

/* ---- TracePath(i, j) of 3.1 (ALGORITHM.md section 4) ------------------------ */

/* A 3-vector in qmcrad trace's JSON, each value over div (a power: N w / N). */
static void json3(const char *key, const double v[3], double div)
{
    printf(",\"%s\":[%.17g,%.17g,%.17g]", key, v[0] / div + 0.0, v[1] / div + 0.0,
           v[2] / div + 0.0);
}

/* --trace: the rest of a step's JSON line, where, which way, what power. */
static void tell(const double x[3], const double d[3], const char *key, const double w[3],
                 int end)
{
    if (trace_out) json3("x", x, 1), json3("d", d, 1), json3(key, w, (double)N);
    if (trace_out && end) printf("}\n");
}

/* Path i of j reflections on the Halton vector v: 2j + 4 numbers. The
   particle carries N w (so that the sums are divided by N once). */
static void trace_path(int j, const double *v)
{
    /* v_0 chooses the emitter k, P(k-1) <= v_0 < P(k), rescaled to u in [0, 1)
       inside that interval; (u, v_1) the start point, area preserving: (s (1 -
       v_1), s v_1), s = sqrt(u); (v_2, v_3) the first direction. */
    int k = 0, t, l = 0, seg = 0;
    while (k + 1 < nemit && cdf[k] <= v[0]) k++;
    double lo = k > 0 ? cdf[k - 1] : 0, u = (v[0] - lo) / (cdf[k] - lo);
    if (u >= 1) u = 0x1.fffffffffffffp-1;
    double x[3], d[3], n[3], w[3] = {w0[k][0], w0[k][1], w0[k][2]}, s = sqrt(u);
    point_on(t = emitter[k], s * (1 - v[1]), s * v[1], x);
    cosine_dir(tri[t].n, v[2], v[3], d);
    if (trace_out) {
        printf("{\"event\":\"start\",\"reflections\":%d,\"coords\":[", j);
        for (int c = 0; c < 2 * j + 4; c++) printf("%s%.17g", c ? "," : "", v[c]);
        printf("],\"emitter\":%d,\"tri\":%d", k, t);
    }
    tell(x, d, "weight", w, 1);
    for (;; seg++) {
        Hit h;
        int found = cast(x, d, 0, t, &h);
        while (found && h.t < coplanar_t && in_plane(t, h.tri, x)) found = cast(x, d, h.t, t, &h);
        if (!found && trace_out) printf("{\"event\":\"escape\",\"segment\":%d", seg);
        if (!found) break;                                /* the particle leaves */
        t = h.tri;
        for (int c = 0; c < 3; c++) phi[t][c] += w[c];   /* Phi_k(x_{l+1}) += w */
        double sgn = d[0] * tri[t].n[0] + d[1] * tri[t].n[1] + d[2] * tri[t].n[2] > 0 ? -1 : 1;
        for (int c = 0; c < 3; c++) n[c] = sgn * tri[t].n[c];  /* back toward d's side */
        double at[3] = {x[0] + h.t * d[0], x[1] + h.t * d[1], x[2] + h.t * d[2]};
        if (trace_out)
            printf("{\"event\":\"hit\",\"segment\":%d,\"tri\":%d,\"element\":%d,\"t\":%.17g",
                   seg, t, t, h.t);
        tell(at, d, "deposit", w, l == j);
        if (l == j) return;                               /* the scheduler's end */
        /* (3.3) w *= rho(x) / rho_bar: fractional absorption, not death. */
        const double *rho = mat[tri[t].m].kd;
        for (int c = 0; c < 3; c++) w[c] *= rho[c] / rho_bar;
        if (trace_out) json3("weight_after", w, (double)N), printf("}\n");
        if (w[0] == 0 && w[1] == 0 && w[2] == 0) return;
        /* Reflect into the hemisphere the particle came from, with
           (v_{2l+4}, v_{2l+5}) for reflection l + 1. */
        point_on(t, h.b1, h.b2, x);
        cosine_dir(n, v[2 * l + 4], v[2 * l + 5], d);
        l++;
    }
    tell(x, d, "lost", w, 1);
}

/* ---- The walk, and (3.4) ----------------------------------------------------- */

int main(int argc, char **argv)
{
    const char *scene = NULL;
    unsigned long long first = 0, last = UINT64_MAX;
    N = 1000000;
    for (int a = 1; a < argc; a++)
        if (!strcmp(argv[a], "-n") && a + 1 < argc) N = (uint64_t)strtod(argv[++a], NULL);
        else if (!strcmp(argv[a], "--trace") && a + 1 < argc)
            trace_out = sscanf(argv[++a], "%llu:%llu", &first, &last) == 2;
        else scene = argv[a];
    if (!scene || N < 1 || N > (1ull << 36))
        return fprintf(stderr, "usage: paper [-n N] [--trace A:B] scene.obj\n"), 2;
    read_scene(scene), scene_quantities(), schedule(N);
    int dims = 2 * (depths > 0 ? depths - 1 : 0) + 4;     /* path 0's reflections */
    Stepper *h = calloc(1, sizeof *h);
    double *v = malloc(MAXD * sizeof *v);
    halton_init(h->dims = dims), phi = calloc((size_t)nt, sizeof *phi);
    /* for j: for i in range j: TracePath(i, j), path i on Halton vector i,
       stepped (checked against the direct radical inverse every 4096). */
    for (uint64_t i = 0; i < N; i++) {
        if (i > 0) step(h, v);                            /* else phi_b(0) = 0 */
        else memset(v, 0, MAXD * sizeof *v);
        for (int d = 0; (i & 4095) == 0 && d < dims; d++)
            if (v[d] != radical_inverse(d, i)) die("paper", 0, "stepped Halton != direct");
        if (i < untraced || i < first || i >= last) continue;
        int j = depths - 1;
        for (; j > 0 && i >= range[j].end; j--) {}        /* ranges fall as j grows */
        trace_path(j, v);
    }
    if (trace_out) return 0;
    /* (3.4) L_k = Le_k + rho_k Phi_k / (pi |A_k|), Phi_k = sum of N w / N. */
    printf("# qmcrad elements v1\n# paths: %llu\n# sequence: halton\n# walk: paper\n"
           "# rho_bar: %.9g\n# elements: %d\n# untraced_paths: %llu\n# index tri area Le_r "
           "Le_g Le_b rho_r rho_g rho_b phi_r phi_g phi_b L_r L_g L_b\n", (unsigned long long)N,
           rho_bar, nt, (unsigned long long)untraced);
    for (int i = 0; i < nt; i++) {
        const double *le = mat[tri[i].m].ke, *rho = mat[tri[i].m].kd, A = tri[i].area;
        double p[3], L[3];
        for (int c = 0; c < 3; c++)
            p[c] = phi[i][c] / (double)N, L[c] = le[c] + (A > 0 ? rho[c] * p[c] / (PI * A) : 0);
        printf("%d %d %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n", i, i,
               A, le[0], le[1], le[2], rho[0], rho[1], rho[2], p[0], p[1], p[2], L[0], L[1], L[2]);
    }
    return 0;
}
