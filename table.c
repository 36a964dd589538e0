/* table.c - the element table (docs/FORMATS.md, "The element table"): a header of
   "# key: value" lines, then one row per element with its area, Le, rho,
   the arriving power phi and the radiance L of (3.4), every number %.9g:
   nine significant digits, within 5e-9 of the double relatively.

   Written through util.c's atomic output, in the "C" locale whatever the
   host chose, so that the bytes depend on the solution alone; read back
   (qr_solution_load) into a qr_Solution whose elements have no corners,
   for qmcrad diff. */
/* pthreads: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

#include "qr_internal.h"

#define ROWS 8192   /* rows a thread formats at a time */
#define THREADS 8   /* formatting threads at most */

/* x, but 0 for -0: in round-to-nearest -0 + 0 is +0, and every other x
   is unchanged, so "-0" is never printed. */
static double unsigned_zero(double x)
{
    return x + 0.0;
}

/* Three values as " %.9g %.9g %.9g". */
static void put3(FILE *f, const double v[3])
{
    fprintf(f, " %.9g %.9g %.9g", unsigned_zero(v[0]), unsigned_zero(v[1]),
            unsigned_zero(v[2]));
}

static int nonzero3(const double v[3])
{
    return v[0] != 0 || v[1] != 0 || v[2] != 0;
}

/* Rows a .. b-1 of the table, formatted by one thread into a buffer of
   their own: printf's %.9g bytes (qrU_g9), so those a serial fprintf
   would give. */
typedef struct Chunk {
    const qr_Solution *sol;
    size_t a, b;
    int v2;
    char *text;
    size_t len, cap;
    int nomem;
} Chunk;

/* n in decimal at p; the end. */
static char *put_integer(char *p, long long n)
{
    char d[24];
    int k = 0;
    unsigned long long u = n < 0 ? 0 - (unsigned long long)n : (unsigned long long)n;
    if (n < 0) *p++ = '-';
    do d[k++] = (char)('0' + u % 10);
    while (u /= 10);
    while (k) *p++ = d[--k];
    return p;
}

/* One row: the index, the triangle, then " %.9g" for each number (qrU_g9:
   printf's bytes), at most 2 * 21 + 16 * 17 bytes. */
static int format_row(const qr_Element *e, size_t i, int v2, char *row)
{
    char *p = put_integer(row, (long long)i);
    *p++ = ' ';
    p = put_integer(p, e->tri);
    *p++ = ' ';
    p += qrU_g9(unsigned_zero(e->area), p);
    const double *v[5] = {e->le, e->rho, e->phi, e->L, e->se_L};
    for (int k = 0; k < (v2 ? 5 : 4); k++)
        for (int c = 0; c < 3; c++) {
            *p++ = ' ';
            p += qrU_g9(unsigned_zero(v[k][c]), p);
        }
    *p++ = '\n';
    return (int)(p - row);
}

static void *format_rows(void *arg)
{
    Chunk *c = arg;
    qrU_Locale loc;
    qrU_locale_begin(&loc);  /* this thread's numbers in the "C" locale */
    c->len = 0;
    for (size_t i = c->a; i < c->b; i++) {
        char row[512];
        int n = format_row(&c->sol->elements[i], i, c->v2, row);
        if (c->cap - c->len < (size_t)n) {
            size_t cap = 2 * c->cap + sizeof row;
            char *more = QR_REALLOC(c->text, cap);
            if (!more) {
                c->nomem = 1;
                break;
            }
            c->text = more;
            c->cap = cap;
        }
        memcpy(c->text + c->len, row, (size_t)n);
        c->len += (size_t)n;
    }
    qrU_locale_end(&loc);
    return NULL;
}

/* Every row to f in order, formatted ROWS at a time on up to THREADS
   threads (the first on the caller's): the table's slowest part is the
   conversion of doubles, and rows do not depend on each other.
   0, or -1 (out of memory). */
static int write_rows(const qr_Solution *sol, FILE *f, int v2)
{
    int nt = qrU_cpus(), rc = 0;
    if (nt > THREADS) nt = THREADS;
    Chunk c[THREADS];
    memset(c, 0, sizeof c);
    for (size_t at = 0; at < sol->nelements && rc == 0;) {
        pthread_t tid[THREADS];
        int started[THREADS] = {0};
        for (int k = 0; k < nt; k++) {
            c[k].sol = sol;
            c[k].v2 = v2;
            c[k].a = at;
            c[k].b = at = sol->nelements - at > ROWS ? at + ROWS : sol->nelements;
            if (k > 0 && c[k].a < c[k].b)
                started[k] = pthread_create(&tid[k], NULL, format_rows, &c[k]) == 0;
        }
        format_rows(&c[0]);
        for (int k = 1; k < nt; k++) {
            if (started[k]) pthread_join(tid[k], NULL);
            else if (c[k].a < c[k].b) format_rows(&c[k]);  /* no thread: here */
        }
        for (int k = 0; k < nt; k++) {
            rc |= c[k].nomem ? -1 : 0;
            if (!c[k].nomem && c[k].a < c[k].b) fwrite(c[k].text, 1, c[k].len, f);
        }
    }
    for (int k = 0; k < nt; k++) QR_FREE(c[k].text);
    return rc;
}

int qr_solution_save(const qr_Solution *sol, const char *path, qr_Error *err)
{
    qrU_Out o;
    int rc = qrU_out_open(&o, path, err);
    if (rc) return rc;
    FILE *f = o.f;
    int v2 = sol->replicas >= 2;  /* v1 stays the format of one solve */
    fprintf(f, "# qmcrad elements v%d\n", v2 ? 2 : 1);
    if (v2) fprintf(f, "# replicas: %d\n", sol->replicas);
    fprintf(f, "# paths: %llu\n", (unsigned long long)sol->paths);
    fprintf(f, "# sequence: %s\n", qr_sequence_name(sol->sequence));
    if (qr_sequence_seeded(sol->sequence))
        fprintf(f, "# seed: %llu\n", (unsigned long long)sol->seed);
    fprintf(f, "# walk: %s\n", qr_walk_name(sol->walk));
    if (sol->specular) fprintf(f, "# specular: on\n");  /* else as before */
    fprintf(f, "# rho_bar: %.9g\n", sol->rho_bar);
    fprintf(f, "# rays: %llu\n", (unsigned long long)sol->rays);
    fprintf(f, "# trace_seconds: %.3f\n", sol->trace_seconds);
    fprintf(f, "# build_seconds: %.3f\n", sol->build_seconds);
    fprintf(f, "# threads: %d\n", sol->threads);
    fprintf(f, "# elements: %zu\n", sol->nelements);
    fprintf(f, "# untraced_paths: %llu\n", (unsigned long long)sol->untraced);
    fprintf(f, "# max_reflections: %d\n", sol->max_reflections);
    fprintf(f, "# emitted:");
    put3(f, sol->emitted);
    if (nonzero3(sol->emitted_sky) || nonzero3(sol->emitted_sun)) {
        fprintf(f, "\n# emitted_faces:");  /* else as before outside light */
        put3(f, sol->emitted_faces);
    }
    if (nonzero3(sol->emitted_sky)) {
        fprintf(f, "\n# emitted_sky:");
        put3(f, sol->emitted_sky);
    }
    if (nonzero3(sol->emitted_sun)) {
        fprintf(f, "\n# emitted_sun:");
        put3(f, sol->emitted_sun);
    }
    fprintf(f, "\n# escaped:");
    put3(f, sol->escaped);
    fprintf(f, "\n# truncated:");
    put3(f, sol->truncated);
    fputc('\n', f);
    if (v2) {
        fprintf(f, "# area_L:");
        put3(f, sol->area_L);
        fprintf(f, "\n# se_area_L:");
        put3(f, sol->se_area_L);
        fputc('\n', f);
    }
    fprintf(f, "# growth: %.9g\n", sol->growth);
    fprintf(f, "# power_unit: %.9g\n", sol->unit);
    fprintf(f, "# index tri area Le_r Le_g Le_b rho_r rho_g rho_b "
               "phi_r phi_g phi_b L_r L_g L_b%s\n",
            v2 ? " se_L_r se_L_g se_L_b" : "");
    if (write_rows(sol, f, v2) != 0) {
        qrU_out_abort(&o);
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    }
    return qrU_out_close(&o, err);
}

/* ---- Reading a table back ------------------------------------------------ */

/* The reader's place in the text, for "file:line:" messages. */
typedef struct Reader {
    const char *name;
    const char *p, *end;
    int line;
    qr_Error *err;
} Reader;

static int bad(Reader *r, const char *what)
{
    return qrU_error(r->err, QR_EINPUT, "%s:%d: %s", r->name, r->line, what);
}

/* The next line into buf (cut at cap - 1, which the caller refuses). */
static int next_line(Reader *r, char *buf, size_t cap)
{
    if (r->p >= r->end) return 0;
    const char *nl = memchr(r->p, '\n', (size_t)(r->end - r->p));
    size_t n = (size_t)((nl ? nl : r->end) - r->p);
    if (n >= cap) n = cap - 1;
    memcpy(buf, r->p, n);
    buf[n] = 0;
    r->p = nl ? nl + 1 : r->end;
    r->line++;
    return 1;
}

/* count numbers from s into x; 0, or -1 if s holds another count. */
static int numbers(const char *s, double *x, int count)
{
    char *end;
    for (int k = 0; k < count; k++) {
        x[k] = strtod(s, &end);
        if (end == s || !isfinite(x[k])) return -1;
        s = end;
    }
    while (*s == ' ' || *s == '\t' || *s == '\r') s++;
    return *s ? -1 : 0;
}

/* A "# key: value" line into the solution; unknown keys are skipped. */
static int header(Reader *r, qr_Solution *sol, const char *line, int *have)
{
    const char *colon = strchr(line, ':');
    if (!colon) return QR_OK;
    size_t k = (size_t)(colon - line);
    const char *v = colon + 1;
    double x[3];
#define KEY(name) (k == sizeof(name) - 1 && !strncmp(line, name, k))
    if (KEY("# elements")) {
        if (numbers(v, x, 1) || x[0] < 0 || x[0] > QR_MAX_ELEMENTS ||
            x[0] != floor(x[0]))
            return bad(r, "bad element count");
        sol->nelements = (size_t)x[0];
        *have = 1;
    } else if (KEY("# paths") || KEY("# rays") || KEY("# seed") ||
               KEY("# untraced_paths")) {
        if (numbers(v, x, 1) || x[0] < 0) return bad(r, "bad count");
        uint64_t n = (uint64_t)x[0];
        if (KEY("# paths")) sol->paths = n;
        else if (KEY("# rays")) sol->rays = n;
        else if (KEY("# seed")) sol->seed = n;
        else sol->untraced = n;
    } else if (KEY("# rho_bar") || KEY("# power_unit") || KEY("# growth")) {
        if (numbers(v, x, 1)) return bad(r, "bad number");
        *(KEY("# rho_bar") ? &sol->rho_bar : KEY("# growth") ? &sol->growth
                                                             : &sol->unit) = x[0];
    } else if (KEY("# area_L") || KEY("# se_area_L")) {
        if (numbers(v, x, 3) || (KEY("# se_area_L") && !(x[0] >= 0 && x[1] >= 0 && x[2] >= 0)))
            return bad(r, "bad area_L");
        memcpy(KEY("# area_L") ? sol->area_L : sol->se_area_L, x, sizeof x);
    } else if (KEY("# emitted") || KEY("# escaped") || KEY("# truncated") ||
               KEY("# emitted_sky") || KEY("# emitted_sun") || KEY("# emitted_faces")) {
        if (numbers(v, x, 3)) return bad(r, "bad power");
        memcpy(KEY("# emitted") ? sol->emitted : KEY("# escaped") ? sol->escaped
               : KEY("# emitted_sky") ? sol->emitted_sky
               : KEY("# emitted_sun") ? sol->emitted_sun
               : KEY("# emitted_faces") ? sol->emitted_faces : sol->truncated,
               x, sizeof x);
    } else if (KEY("# replicas")) {
        if (numbers(v, x, 1) || x[0] < 2 || x[0] > 1024 || x[0] != floor(x[0]))
            return bad(r, "bad replica count");
        sol->replicas = (int)x[0];
    } else if (KEY("# sequence")) {
        while (*v == ' ') v++;
        if (qr_sequence_parse(v, &sol->sequence)) return bad(r, "unknown sequence");
    } else if (KEY("# walk")) {
        while (*v == ' ') v++;
        if (qr_walk_parse(v, &sol->walk)) return bad(r, "unknown walk");
    } else if (KEY("# specular")) {
        while (*v == ' ') v++;
        if (strcmp(v, "on")) return bad(r, "specular is 'on' or absent");
        sol->specular = 1;
    }
#undef KEY
    return QR_OK;
}

/* The rows: index tri area Le rho phi L (v2: and se_L), in order. */
static int rows(Reader *r, qr_Solution *sol, int v2, char *line, size_t cap)
{
    for (size_t i = 0; i < sol->nelements; i++) {
        double x[18];
        if (!next_line(r, line, cap)) return bad(r, "fewer rows than elements");
        if (numbers(line, x, v2 ? 18 : 15) || x[0] != (double)i || x[1] < 0 ||
            x[1] != floor(x[1]) || x[1] > INT32_MAX || x[2] < 0)
            return bad(r, v2 ? "not a row of 18 numbers: index tri area Le rho "
                               "phi L se_L"
                             : "not a row of 15 numbers: index tri area Le rho "
                               "phi L");
        qr_Element *e = &sol->elements[i];
        e->tri = (int32_t)x[1];
        e->area = x[2];
        for (int c = 0; c < 3; c++) {
            e->le[c] = x[3 + c];
            e->rho[c] = x[6 + c];
            e->phi[c] = x[9 + c];
            e->L[c] = x[12 + c];
            e->se_L[c] = v2 ? x[15 + c] : 0;
            if (e->se_L[c] < 0) return bad(r, "a negative standard error");
        }
    }
    while (next_line(r, line, cap))
        if (line[strspn(line, " \t\r")]) return bad(r, "more rows than elements");
    return QR_OK;
}

int qr_solution_parse(qr_Solution **out, const char *name, const char *data,
                      size_t len, qr_Error *err)
{
    Reader r = {name, data, data + len, 0, err};
    char line[1024];
    int have = 0, rc = QR_OK;
    *out = NULL;
    qr_Solution *sol = qrU_calloc(1, sizeof *sol);
    if (!sol) return qrU_error(err, QR_ENOMEM, "%s: out of memory", name);
    qrU_Locale loc;
    qrU_locale_begin(&loc);
    int v2 = 0;
    if (!next_line(&r, line, sizeof line) ||
        (strcmp(line, "# qmcrad elements v1") &&
         !(v2 = !strcmp(line, "# qmcrad elements v2"))))
        rc = qrU_error(err, QR_EINPUT, "%s:1: not a qmcrad element table (v1 or v2)", name);
    sol->replicas = 1;
    sol->walk = QR_WALK_PAPER;  /* tables without a walk line came from it */
    while (rc == QR_OK && next_line(&r, line, sizeof line) &&
           strncmp(line, "# index ", 8))
        rc = line[0] == '#' ? header(&r, sol, line, &have)
                            : bad(&r, "a row before the column names");
    if (rc == QR_OK && !have) rc = bad(&r, "no '# elements:' line");
    if (rc == QR_OK && v2 != (sol->replicas >= 2))
        rc = bad(&r, v2 ? "a v2 table without '# replicas:'"
                        : "a v1 table with '# replicas:'");
    if (rc == QR_OK) {
        sol->elements = qrU_calloc(sol->nelements + 1, sizeof *sol->elements);
        rc = sol->elements ? rows(&r, sol, v2, line, sizeof line)
                           : qrU_error(err, QR_ENOMEM, "%s: out of memory", name);
    }
    qrU_locale_end(&loc);
    if (rc != QR_OK) {
        qr_solution_free(sol);
        return rc;
    }
    if (!nonzero3(sol->emitted_sky) && !nonzero3(sol->emitted_sun))  /* the faces alone */
        memcpy(sol->emitted_faces, sol->emitted, sizeof sol->emitted);
    *out = sol;
    return QR_OK;
}

int qr_solution_load(qr_Solution **out, const char *path, qr_Error *err)
{
    char *data;
    size_t len;
    const char *why = NULL;
    *out = NULL;
    /* Plain or gzipped; a line of over 1 MiB, or a first line that is not
       a table's, stops the read at once. */
    int e = qrZ_read_text(path, 0, 1 << 20, "# qmcrad elements v", &data, &len, &why);
    if (e == ENOMEM) return qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    if (e == QR_READ_LONGLINE)
        return qrU_error(err, QR_EINPUT, "%s: a line longer than 1 MiB: not an "
                         "element table", path);
    if (e == QR_READ_NOTMAGIC)
        return qrU_error(err, QR_EINPUT, "%s:1: not a qmcrad element table (v1 or v2)",
                         path);
    if (e == QR_READ_GZIP)
        return qrU_error(err, QR_EINPUT, "%s: %s", path, why ? why : "bad gzip data");
    if (e) return qrU_error(err, QR_EIO, "%s: cannot read: %s", path, strerror(e));
    int rc = qr_solution_parse(out, path, data, len, err);
    QR_FREE(data);
    return rc;
}
