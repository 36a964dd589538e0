/* partial.c - partials and states: one solution's paths traced in shards
   (--paths A:B, on other machines or at other times) or in several runs
   (--save-state, --resume), each kept as its integer power sums, merged
   into the table a single run writes, byte for byte (docs/FORMATS.md,
   "Partials").

   Why it is exact: path i is a pure function of (scene, N, i), and the
   walk sums powers as 128-bit integers in a unit fixed by the scene alone,
   with N w_0 = P_k / p_k (walk.c), so the sums of disjoint ranges of paths
   add up to the sums of their union whatever the order; the rows are then
   computed from the sums as qmcrad.c computes them. A partial records the
   scene's hash (geometry, materials, textures, and the options that change
   the paths), N, and what the table's header needs, every double printed
   to 17 digits, so read back exactly; a state adds the paths' stops, as
   binary records after the text. The last line is a checksum of all the
   bytes before it, so a truncated or corrupt file is refused. */
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <string.h>

#include "qr_internal.h"

#define MAGIC "# qmcrad partial v2"
#define STOP_BYTES 88  /* a stop record: 8 + 4 + 2 + 2 + 9 * 8 */

/* The output with the checksum of what it has written. */
typedef struct Writer {
    qrU_Out o;
    qrU_Check check;
} Writer;

static void put(Writer *w, const void *p, size_t n)
{
    fwrite(p, 1, n, w->o.f);
    qrU_check_add(&w->check, p, n);
}

#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
static void putf(Writer *w, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    put(w, buf, n < 0 ? 0 : (size_t)n < sizeof buf ? (size_t)n : sizeof buf - 1);
}

static void put_sums(Writer *w, const qr_Sum s[3])
{
    char a[40], b[40], c[40];
    putf(w, " %s %s %s", qrU_sum_format(s[0], a), qrU_sum_format(s[1], b),
         qrU_sum_format(s[2], c));
}

/* Little-endian fields of a stop record. */
static void put_u(unsigned char *p, uint64_t x, int bytes)
{
    for (int b = 0; b < bytes; b++) p[b] = (unsigned char)(x >> (8 * b));
}

static uint64_t get_u(const unsigned char *p, int bytes)
{
    uint64_t x = 0;
    for (int b = 0; b < bytes; b++) x |= (uint64_t)p[b] << (8 * b);
    return x;
}

static void put_f(unsigned char *p, double x)
{
    uint64_t u;
    memcpy(&u, &x, 8);
    put_u(p, u, 8);
}

static double get_f(const unsigned char *p)
{
    uint64_t u = get_u(p, 8);
    double x;
    memcpy(&x, &u, 8);
    return x;
}

static void stop_encode(const qr_Stop *s, unsigned char p[STOP_BYTES])
{
    put_u(p, s->path, 8);
    put_u(p + 8, (uint32_t)s->tri, 4);
    put_u(p + 12, s->reflections, 2);
    put_u(p + 14, s->segment, 2);
    const double f[9] = {s->b[0], s->b[1], s->d[0], s->d[1], s->d[2],
                         s->power[0], s->power[1], s->power[2], s->survival};
    for (int k = 0; k < 9; k++) put_f(p + 16 + 8 * k, f[k]);
}

static void stop_decode(const unsigned char *p, qr_Stop *s)
{
    s->path = get_u(p, 8);
    s->tri = (int32_t)(uint32_t)get_u(p + 8, 4);
    s->reflections = (uint16_t)get_u(p + 12, 2);
    s->segment = (uint16_t)get_u(p + 14, 2);
    double f[9];
    for (int k = 0; k < 9; k++) f[k] = get_f(p + 16 + 8 * k);
    memcpy(s->b, f, sizeof s->b);
    memcpy(s->d, f + 2, sizeof s->d);
    memcpy(s->power, f + 5, sizeof s->power);
    s->survival = f[8];
}

static int nonzero(const double v[3])
{
    return v[0] != 0 || v[1] != 0 || v[2] != 0;
}

static void put_emitted(Writer *w, const char *kind, const double e[3])
{
    putf(w, "# emitted_%s: %.17g %.17g %.17g\n", kind, e[0], e[1], e[2]);
}

int qr_partial_save(const qr_Solution *sol, const char *path, qr_Error *err)
{
    if (!sol->sums)
        return qrU_error(err, QR_EINPUT, "%s: this solution keeps no sums (a mean "
                         "of replicas): no partial", path);
    Writer w;
    int rc = qrU_out_open(&w.o, path, err);
    if (rc != QR_OK) return rc;
    qrU_check_init(&w.check);
    size_t n = sol->nelements;
    putf(&w, MAGIC "\n# kind: %s\n# scene_hash: %016" PRIx64 "\n# paths: %" PRIu64
             "\n# shard: %" PRIu64 " %" PRIu64 "\n", sol->state ? "state" : "partial",
         sol->scene_hash, sol->paths,
         sol->shard_begin, sol->shard_end);
    for (size_t k = 0; k < sol->ndone; k++)
        putf(&w, "# done: %" PRIu64 " %" PRIu64 "\n", sol->done[k][0], sol->done[k][1]);
    putf(&w, "# sequence: %s\n# seed: %" PRIu64 "\n# walk: %s\n# specular: %d\n"
             "# rho_bar: %.17g\n# rays: %" PRIu64 "\n# trace_seconds: %.17g\n"
             "# build_seconds: %.17g\n# threads: %d\n# elements: %zu\n"
             "# untraced_paths: %" PRIu64 "\n# max_reflections: %d\n",
         qr_sequence_name(sol->sequence), sol->seed, qr_walk_name(sol->walk),
         sol->specular, sol->rho_bar, sol->rays, sol->trace_seconds,
         sol->build_seconds, sol->threads, n, sol->untraced, sol->max_reflections);
    putf(&w, "# emitted: %.17g %.17g %.17g\n# growth: %.17g\n# sum_exp: %d\n"
             "# levels: %d\n", sol->emitted[0], sol->emitted[1], sol->emitted[2],
         sol->growth, sol->sum_exp, sol->nlevels);
    /* Each kind's share, with outside light only (else as before it). */
    int sky = nonzero(sol->emitted_sky), sun = nonzero(sol->emitted_sun);
    if (sky || sun) put_emitted(&w, "faces", sol->emitted_faces);
    if (sky) put_emitted(&w, "sky", sol->emitted_sky);
    if (sun) put_emitted(&w, "sun", sol->emitted_sun);
    putf(&w, "# escaped_sum:");
    put_sums(&w, sol->sums[n]);
    putf(&w, "\n# truncated_sum:");
    put_sums(&w, sol->sums[n + 1]);
    putf(&w, "\n");
    for (int l = 0; l < sol->nlevels; l++) {
        const qr_Sum *s = sol->sums[n + 2 + (size_t)l];
        if (!(s[0].lo | s[0].hi | s[1].lo | s[1].hi | s[2].lo | s[2].hi)) continue;
        putf(&w, "# level_sum: %d", l);
        put_sums(&w, s);
        putf(&w, "\n");
    }
    putf(&w, "# index tri area Le_r Le_g Le_b rho_r rho_g rho_b sum_r sum_g sum_b\n");
    for (size_t e = 0; e < n; e++) {
        const qr_Element *el = &sol->elements[e];
        putf(&w, "%zu %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g", e, (int)el->tri,
             el->area, el->le[0], el->le[1], el->le[2], el->rho[0], el->rho[1],
             el->rho[2]);
        put_sums(&w, sol->sums[e]);
        putf(&w, "\n");
    }
    size_t nstops = sol->state ? sol->nstops : 0;
    putf(&w, "# stops: %zu\n", nstops);
    for (size_t k = 0; k < nstops; k++) {
        unsigned char rec[STOP_BYTES];
        stop_encode(&sol->stops[k], rec);
        put(&w, rec, sizeof rec);
    }
    uint64_t sum = qrU_check_end(&w.check);
    fprintf(w.o.f, "# checksum: %016" PRIx64 "\n", sum);
    return qrU_out_close(&w.o, err);
}

/* ---- Reading ------------------------------------------------------------------ */

typedef struct Partial {
    qr_Solution *sol;    /* the header, the rows; phi not yet computed */
    const char *name;
    size_t ndone_max;
    int have_exp;        /* a sum_exp line was read */
    int kind;            /* -1 no kind line (before it: a state if it has
                            stops), 0 partial, 1 state */
    size_t len;          /* the file's bytes: a bound on its rows */
} Partial;

static int bad(qr_Error *err, const char *name, int line, const char *what)
{
    return qrU_error(err, QR_EINPUT, "%s:%d: %s", name, line, what);
}

/* The value after "# key: " on this line, or NULL. */
static const char *value_of(const char *line, const char *key)
{
    size_t n = strlen(key);
    return !strncmp(line, "# ", 2) && !strncmp(line + 2, key, n) && line[2 + n] == ':'
         ? line + 3 + n : NULL;
}

/* Three sums at v, and nothing after them. */
static int scan_sums(const char *v, qr_Sum s[3])
{
    for (int c = 0; c < 3; c++) {
        while (*v == ' ') v++;
        if (!(v = qrU_sum_scan(v, &s[c]))) return -1;
    }
    return *v ? -1 : 0;
}

static int parse_header_line(Partial *p, const char *line, int ln, qr_Error *err)
{
    qr_Solution *s = p->sol;
    const char *v;
    char name[64];
    int level;
    if ((v = value_of(line, "kind"))) {
        if (sscanf(v, " %63s", name) != 1 || (strcmp(name, "partial") && strcmp(name, "state")))
            return bad(err, p->name, ln, "kind is 'partial' or 'state'");
        p->kind = !strcmp(name, "state");
    } else if ((v = value_of(line, "scene_hash"))) {
        if (sscanf(v, " %" SCNx64, &s->scene_hash) != 1) return bad(err, p->name, ln, "bad scene_hash");
    } else if ((v = value_of(line, "paths"))) {
        if (sscanf(v, " %" SCNu64, &s->paths) != 1 || s->paths < 1 || s->paths > QR_MAX_PATHS)
            return bad(err, p->name, ln, "bad paths");
    } else if ((v = value_of(line, "shard"))) {
        if (sscanf(v, " %" SCNu64 " %" SCNu64, &s->shard_begin, &s->shard_end) != 2 ||
            s->shard_begin > s->shard_end || s->shard_end > s->paths)
            return bad(err, p->name, ln, "bad shard (not inside 0 .. paths)");
    } else if ((v = value_of(line, "done"))) {
        uint64_t a, b;
        if (sscanf(v, " %" SCNu64 " %" SCNu64, &a, &b) != 2 || a >= b ||
            a < s->shard_begin || b > s->shard_end ||
            (s->ndone && a <= s->done[s->ndone - 1][1]))
            return bad(err, p->name, ln, "bad done interval (not in order inside the shard)");
        if (s->ndone == p->ndone_max) {
            size_t m = p->ndone_max ? 2 * p->ndone_max : 4;
            void *d = QR_REALLOC(s->done, m * sizeof *s->done);
            if (!d) return qrU_error(err, QR_ENOMEM, "%s: out of memory", p->name);
            s->done = d;
            p->ndone_max = m;
        }
        s->done[s->ndone][0] = a;
        s->done[s->ndone++][1] = b;
    } else if ((v = value_of(line, "sequence"))) {
        if (sscanf(v, " %63s", name) != 1 || qr_sequence_parse(name, &s->sequence))
            return bad(err, p->name, ln, "unknown sequence");
    } else if ((v = value_of(line, "seed"))) {
        if (sscanf(v, " %" SCNu64, &s->seed) != 1) return bad(err, p->name, ln, "bad seed");
    } else if ((v = value_of(line, "walk"))) {
        if (sscanf(v, " %63s", name) != 1 || qr_walk_parse(name, &s->walk))
            return bad(err, p->name, ln, "unknown walk");
    } else if ((v = value_of(line, "specular"))) {
        if (sscanf(v, " %d", &s->specular) != 1) return bad(err, p->name, ln, "bad specular");
    } else if ((v = value_of(line, "rho_bar"))) {
        if (sscanf(v, " %lf", &s->rho_bar) != 1) return bad(err, p->name, ln, "bad rho_bar");
    } else if ((v = value_of(line, "rays"))) {
        if (sscanf(v, " %" SCNu64, &s->rays) != 1) return bad(err, p->name, ln, "bad rays");
    } else if ((v = value_of(line, "trace_seconds"))) {
        if (sscanf(v, " %lf", &s->trace_seconds) != 1) return bad(err, p->name, ln, "bad seconds");
    } else if ((v = value_of(line, "build_seconds"))) {
        if (sscanf(v, " %lf", &s->build_seconds) != 1) return bad(err, p->name, ln, "bad seconds");
    } else if ((v = value_of(line, "threads"))) {
        if (sscanf(v, " %d", &s->threads) != 1) return bad(err, p->name, ln, "bad threads");
    } else if ((v = value_of(line, "elements"))) {
        if (s->elements || sscanf(v, " %zu", &s->nelements) != 1 ||
            s->nelements > QR_MAX_ELEMENTS)
            return bad(err, p->name, ln, "bad element count");
        /* A row is at least "0 0 0 0 0 0 0 0 0 0 0 0\n": no allocation
           for rows the file cannot hold. */
        if (s->nelements > p->len / 24)
            return bad(err, p->name, ln, "more elements than the file has room for");
        s->elements = qrU_calloc(s->nelements + 1, sizeof *s->elements);
        s->sums = qrU_calloc(s->nelements + 2 + QRW_LEVELS, sizeof *s->sums);
        if (!s->elements || !s->sums)
            return qrU_error(err, QR_ENOMEM, "%s: out of memory", p->name);
    } else if ((v = value_of(line, "untraced_paths"))) {
        if (sscanf(v, " %" SCNu64, &s->untraced) != 1) return bad(err, p->name, ln, "bad untraced_paths");
    } else if ((v = value_of(line, "max_reflections"))) {
        if (sscanf(v, " %d", &s->max_reflections) != 1) return bad(err, p->name, ln, "bad max_reflections");
    } else if ((v = value_of(line, "emitted"))) {
        if (sscanf(v, " %lf %lf %lf", &s->emitted[0], &s->emitted[1], &s->emitted[2]) != 3)
            return bad(err, p->name, ln, "bad emitted");
    } else if ((v = value_of(line, "emitted_sky")) || (v = value_of(line, "emitted_sun")) ||
               (v = value_of(line, "emitted_faces"))) {
        double *e = !strncmp(line, "# emitted_sky", 13) ? s->emitted_sky
                  : !strncmp(line, "# emitted_sun", 13) ? s->emitted_sun : s->emitted_faces;
        if (sscanf(v, " %lf %lf %lf", &e[0], &e[1], &e[2]) != 3)
            return bad(err, p->name, ln, "bad emitted");
    } else if ((v = value_of(line, "growth"))) {
        if (sscanf(v, " %lf", &s->growth) != 1) return bad(err, p->name, ln, "bad growth");
    } else if ((v = value_of(line, "sum_exp"))) {
        if (sscanf(v, " %d", &s->sum_exp) != 1 || s->sum_exp < -1100 || s->sum_exp > 1100)
            return bad(err, p->name, ln, "bad sum_exp");
        s->unit = ldexp(1.0 / (double)(s->paths ? s->paths : 1), s->sum_exp);
        p->have_exp = 1;
    } else if ((v = value_of(line, "levels"))) {
        if (sscanf(v, " %d", &s->nlevels) != 1 || (s->nlevels != 0 && s->nlevels != QRW_LEVELS))
            return bad(err, p->name, ln, "bad levels");
    } else if ((v = value_of(line, "escaped_sum")) || (v = value_of(line, "truncated_sum"))) {
        if (!s->sums) return bad(err, p->name, ln, "sums before the element count");
        if (scan_sums(v, s->sums[s->nelements + (line[2] == 't')]))
            return bad(err, p->name, ln, "bad sums");
    } else if ((v = value_of(line, "level_sum"))) {
        int used = 0;
        if (!s->sums) return bad(err, p->name, ln, "sums before the element count");
        if (sscanf(v, " %d%n", &level, &used) != 1 || level < 0 || level >= s->nlevels ||
            scan_sums(v + used, s->sums[s->nelements + 2 + (size_t)level]))
            return bad(err, p->name, ln, "bad level_sum");
    }
    return QR_OK;
}

/* An element row: "index tri area le3 rho3 sum3". */
static int parse_row(Partial *p, const char *line, size_t row, int ln, qr_Error *err)
{
    qr_Solution *s = p->sol;
    qr_Element *el = row < s->nelements ? &s->elements[row] : NULL;
    size_t idx;
    int tri, used = 0;
    if (!el)
        return bad(err, p->name, ln, s->elements ? "more rows than elements"
                                                 : "a row before the element count");
    if (sscanf(line, "%zu %d %lf %lf %lf %lf %lf %lf %lf%n", &idx, &tri, &el->area,
               &el->le[0], &el->le[1], &el->le[2], &el->rho[0], &el->rho[1],
               &el->rho[2], &used) != 9 || idx != row ||
        scan_sums(line + used, s->sums[row]))
        return bad(err, p->name, ln, "malformed row");
    el->tri = tri;
    return QR_OK;
}

/* The stop records at data (count of them, checked in bounds). */
static int parse_stops(Partial *p, const unsigned char *data, size_t count, int ln,
                       qr_Error *err)
{
    qr_Solution *s = p->sol;
    s->stops = qrU_calloc(count ? count : 1, sizeof *s->stops);
    if (!s->stops) return qrU_error(err, QR_ENOMEM, "%s: out of memory", p->name);
    for (size_t k = 0; k < count; k++) {
        qr_Stop *t = &s->stops[k];
        stop_decode(data + k * STOP_BYTES, t);
        if (t->path < s->shard_begin || t->path >= s->shard_end ||
            (k && t->path <= s->stops[k - 1].path) || t->tri < 0)
            return qrU_error(err, QR_EINPUT, "%s:%d: stop record %zu is bad (path "
                             "%" PRIu64 " not in order inside the shard)", p->name,
                             ln, k, t->path);
    }
    s->nstops = count;
    return QR_OK;
}

/* A file without outside light has no emitted_faces line: then the faces
   emitted all, as qr_solve has it. */
static void faces_only(qr_Solution *s)
{
    if (!nonzero(s->emitted_sky) && !nonzero(s->emitted_sun))
        memcpy(s->emitted_faces, s->emitted, sizeof s->emitted);
}

/* What the walk and the rows would trust, checked as a state's are
   (qmcrad.c, state_check): a file can pass its checksum and still be made
   up. Every number finite and in its range, every sum below 2^126 (walk.c's
   bound for all N paths), and the unit such that such sums stay finite. */
static int check_fields(Partial *p, qr_Error *err)
{
    const qr_Solution *s = p->sol;
    const char *why = NULL;
    int ok = s->rho_bar >= 0 && s->rho_bar <= 1 && s->growth >= 0 && isfinite(s->growth) &&
             s->trace_seconds >= 0 && isfinite(s->trace_seconds) && s->build_seconds >= 0 &&
             isfinite(s->build_seconds);
    for (int c = 0; c < 3; c++)
        ok &= s->emitted[c] >= 0 && isfinite(s->emitted[c]) && s->emitted_sky[c] >= 0 &&
              isfinite(s->emitted_sky[c]) && s->emitted_sun[c] >= 0 && isfinite(s->emitted_sun[c]) &&
              s->emitted_faces[c] >= 0 && isfinite(s->emitted_faces[c]);
    if (!ok) why = "a header number that is not finite or out of its range";
    else if (s->threads < 1 || s->threads > 1024 || s->max_reflections < 0 ||
             s->max_reflections > QR_MAX_REFLECTIONS || s->untraced > s->paths ||
             s->shard_end > s->paths || (s->specular != 0 && s->specular != 1))
        why = "a header count out of its range";
    else if (s->sum_exp > 1023 - 127 - 64)
        why = "a sum_exp so large that its sums are beyond a double";
    size_t nsums = s->nelements + 2 + (size_t)s->nlevels;
    for (size_t e = 0; e < s->nelements && !why; e++) {
        const qr_Element *el = &s->elements[e];
        int fine = el->tri >= 0 && el->area >= 0 && isfinite(el->area);
        for (int c = 0; c < 3; c++)
            fine &= el->le[c] >= 0 && isfinite(el->le[c]) && el->rho[c] >= 0 && el->rho[c] <= 1;
        if (!fine) why = "an element row with a number not finite or out of its range";
    }
    for (size_t e = 0; e < nsums && !why; e++)
        for (int c = 0; c < 3; c++)
            if (s->sums[e][c].hi >> 62) why = "a sum of 2^126 or more (real sums stay below)";
    return why ? qrU_error(err, QR_EINPUT, "%s: %s", p->name, why) : QR_OK;
}

static int parse_partial(Partial *p, const char *data, size_t len, qr_Error *err)
{
    size_t row = 0;
    int ln = 0, stops = 0;
    int rc = QR_OK;
    for (size_t i = 0; i < len && rc == QR_OK && !stops;) {
        size_t j = i;
        while (j < len && data[j] != '\n') j++;
        char line[1024];
        ln++;
        if (j - i >= sizeof line) {
            rc = bad(err, p->name, ln, "a line too long");
            break;
        }
        memcpy(line, data + i, j - i);
        line[j - i] = 0;
        i = j + 1;
        const char *v;
        if ((v = value_of(line, "stops"))) {
            size_t count;
            int used = 0;
            if (sscanf(v, " %zu%n", &count, &used) != 1 || v[used] ||
                count > (len - (i < len ? i : len)) / STOP_BYTES)
                rc = bad(err, p->name, ln, "bad stop count (more records than the file holds)");
            else if ((len - i) != count * STOP_BYTES)
                rc = bad(err, p->name, ln, "bytes after the stop records");
            else
                rc = parse_stops(p, (const unsigned char *)data + i, count, ln, err);
            stops = 1;
        } else if (line[0] == '#') {
            rc = parse_header_line(p, line, ln, err);
        } else {
            rc = parse_row(p, line, row++, ln, err);
        }
    }
    if (rc == QR_OK && !stops) rc = bad(err, p->name, ln, "no '# stops:' line");
    if (rc == QR_OK && (!p->sol->elements || row != p->sol->nelements))
        rc = bad(err, p->name, ln, "fewer rows than elements");
    if (rc == QR_OK && !p->have_exp)
        rc = bad(err, p->name, ln, "no sum_exp");
    if (rc == QR_OK && p->kind == 0 && p->sol->nstops)
        rc = bad(err, p->name, ln, "a partial with stops (only a state has them)");
    if (rc == QR_OK) rc = check_fields(p, err);
    if (rc == QR_OK) faces_only(p->sol);
    return rc;
}

/* Every row's phi and L finite (sums below 2^126 can still exceed a
   double in a made-up unit or area). */
static int rows_finite(const qr_Solution *m, const char *name, qr_Error *err)
{
    for (size_t e = 0; e < m->nelements; e++)
        for (int c = 0; c < 3; c++)
            if (!isfinite(m->elements[e].phi[c]) || !isfinite(m->elements[e].L[c]))
                return qrU_error(err, QR_EINPUT, "%s: element %zu's radiance is beyond a "
                                 "double's range: not a partial of a real solution",
                                 name, e);
    return QR_OK;
}

/* qr_partial_parse, the rows' phi and L computed from the sums if rows
   (a merge adds the sums first and computes them once, at the end). */
static int parse_bytes(qr_Solution **sol, const char *path, const char *data, size_t len,
                       int rows, qr_Error *err)
{
    *sol = NULL;
    /* The first line names the format; the last is the checksum of all
       before it, and has a fixed length: binary stop records may hold any
       byte, '\n' too, up to it. */
    static const char v1[] = "# qmcrad partial v1\n", sum_key[] = "# checksum: ";
    size_t trailer = sizeof sum_key - 1 + 16 + 1, last = len >= trailer ? len - trailer : 0;
    uint64_t want = 0;
    int rc = QR_OK, used = 0;
    if (len >= sizeof v1 - 1 && !memcmp(data, v1, sizeof v1 - 1))
        rc = qrU_error(err, QR_EINPUT, "%s:1: a partial of an earlier qmcrad (v1), whose "
                       "sums are in another unit: trace those paths again", path);
    else if (len < sizeof MAGIC || memcmp(data, MAGIC "\n", sizeof MAGIC))
        rc = qrU_error(err, QR_EINPUT, "%s:1: not a qmcrad partial or state (no '"
                       MAGIC "' line)", path);
    else if (len < trailer || data[len - 1] != '\n' ||
             memcmp(data + last, sum_key, sizeof sum_key - 1) ||
             sscanf(data + last + sizeof sum_key - 1, "%16" SCNx64 "%n", &want, &used) != 1 ||
             used != 16)
        rc = qrU_error(err, QR_EINPUT, "%s: truncated: its last line is not its "
                       "checksum", path);
    if (rc == QR_OK) {
        qrU_Check c;
        qrU_check_init(&c);
        qrU_check_add(&c, data, last);
        uint64_t got = qrU_check_end(&c);
        if (got != want)
            rc = qrU_error(err, QR_EINPUT, "%s: corrupt: its checksum is %016" PRIx64
                           ", its bytes give %016" PRIx64, path, want, got);
    }
    Partial p = {NULL, path, 0, 0, -1, len};
    if (rc == QR_OK && !(p.sol = qrU_calloc(1, sizeof(qr_Solution))))
        rc = qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    if (rc == QR_OK) {
        qrU_Locale loc;
        qrU_locale_begin(&loc);
        rc = parse_partial(&p, data, last, err);
        qrU_locale_end(&loc);
    }
    if (rc == QR_OK) {
        p.sol->replicas = 1;
        p.sol->state = p.kind < 0 ? p.sol->nstops > 0 : p.kind;
        if (rows) qr_solution_resum(p.sol);
        if (rows && (rc = rows_finite(p.sol, path, err)) != QR_OK) {
            qr_solution_free(p.sol);
            return rc;
        }
        *sol = p.sol;
    } else {
        qr_solution_free(p.sol);
    }
    return rc;
}

int qr_partial_parse(qr_Solution **sol, const char *path, const char *data, size_t len,
                     qr_Error *err)
{
    return parse_bytes(sol, path, data, len, 1, err);
}

/* qr_partial_load, the rows computed if rows (parse_bytes). */
static int load(qr_Solution **sol, const char *path, int rows, qr_Error *err)
{
    char *data;
    size_t len;
    *sol = NULL;
    /* Its first bytes must be a partial's: an endless device stops there. */
    int e = qrU_read(path, 0, 0, "# qmcrad partial v", &data, &len);
    if (e == QR_READ_NOTMAGIC)
        return qrU_error(err, QR_EINPUT, "%s:1: not a qmcrad partial or state (no '"
                         MAGIC "' line)", path);
    if (e)
        return qrU_error(err, e == ENOMEM ? QR_ENOMEM : QR_EIO, "%s: cannot read: %s",
                         path, qrU_read_error(e));
    int rc = parse_bytes(sol, path, data, len, rows, err);
    QR_FREE(data);
    return rc;
}

int qr_partial_load(qr_Solution **sol, const char *path, qr_Error *err)
{
    return load(sol, path, 1, err);
}

/* ---- Merging ------------------------------------------------------------------- */

/* 1 if partials (or states) a and b are of the same scene and options,
   whatever their N: the same hash, walk, sequence, unit and element rows
   but for the sums. */
static int same_solution(const qr_Solution *a, const qr_Solution *b)
{
    if (a->scene_hash != b->scene_hash || a->sequence != b->sequence ||
        a->seed != b->seed || a->walk != b->walk || a->specular != b->specular ||
        a->rho_bar != b->rho_bar || a->nelements != b->nelements ||
        a->growth != b->growth || a->sum_exp != b->sum_exp ||
        a->nlevels != b->nlevels || memcmp(a->emitted, b->emitted, sizeof a->emitted) ||
        memcmp(a->emitted_sky, b->emitted_sky, sizeof a->emitted_sky) ||
        memcmp(a->emitted_sun, b->emitted_sun, sizeof a->emitted_sun) ||
        memcmp(a->emitted_faces, b->emitted_faces, sizeof a->emitted_faces))
        return 0;
    for (size_t e = 0; e < a->nelements; e++) {
        const qr_Element *x = &a->elements[e], *y = &b->elements[e];
        if (x->tri != y->tri || x->area != y->area || memcmp(x->le, y->le, sizeof x->le) ||
            memcmp(x->rho, y->rho, sizeof x->rho))
            return 0;
    }
    return 1;
}

typedef struct Range {
    uint64_t begin, end;
    const char *name;
} Range;

static int by_begin(const void *a, const void *b)
{
    const Range *x = a, *y = b;
    return (x->begin > y->begin) - (x->begin < y->begin);
}

/* The ranges, sorted, cover 0 .. n-1 exactly once; or the message. */
static int check_cover(Range *r, size_t k, uint64_t n, qr_Error *err)
{
    qsort(r, k, sizeof *r, by_begin);
    uint64_t next = 0;
    for (size_t i = 0; i < k; i++) {
        if (r[i].begin > next)
            return qrU_error(err, QR_EINPUT, "paths %" PRIu64 " .. %" PRIu64 " are in "
                             "no partial (a gap before %s)", next, r[i].begin - 1, r[i].name);
        if (r[i].begin < next)
            return qrU_error(err, QR_EINPUT, "paths %" PRIu64 " .. %" PRIu64 " are in "
                             "two partials (%s overlaps the one before)", r[i].begin,
                             (r[i].end < next ? r[i].end : next) - 1, r[i].name);
        next = r[i].end;
    }
    if (next != n)
        return qrU_error(err, QR_EINPUT, "paths %" PRIu64 " .. %" PRIu64 " are in no "
                         "partial (after %s)", next, n - 1, r[k - 1].name);
    return QR_OK;
}

/* A partial traced all of its shard: not an interrupted run's state. */
static int check_whole(const qr_Solution *s, const char *name, qr_Error *err)
{
    if (s->shard_begin == s->shard_end ||
        (s->ndone == 1 && s->done[0][0] == s->shard_begin && s->done[0][1] == s->shard_end))
        return QR_OK;
    uint64_t gap = s->ndone && s->done[0][0] == s->shard_begin ? s->done[0][1] : s->shard_begin;
    return qrU_error(err, QR_EINPUT, "%s: an interrupted run's state (paths from %" PRIu64
                     " of its shard %" PRIu64 " .. %" PRIu64 " not traced): finish it "
                     "first with --resume", name, gap, s->shard_begin, s->shard_end - 1);
}

int qr_partials_merge(qr_Solution **out, const char *const *paths, size_t n,
                      qr_Error *err)
{
    *out = NULL;
    if (n == 0) return qrU_error(err, QR_EINPUT, "no partials to merge");
    Range *r = qrU_calloc(n, sizeof *r);
    if (!r) return qrU_error(err, QR_ENOMEM, "out of memory");
    /* One partial at a time, added into the first: memory for two. The
       one of the lowest paths gives the header's threads. */
    qr_Solution *m = NULL, *s = NULL;
    int rc = QR_OK, threads = 0;
    uint64_t lowest = UINT64_MAX;
    for (size_t k = 0; k < n && rc == QR_OK; k++) {
        if ((rc = load(&s, paths[k], 0, err)) != QR_OK) break;
        if ((rc = check_whole(s, paths[k], err)) != QR_OK) break;
        r[k] = (Range){s->shard_begin, s->shard_end, paths[k]};
        if (s->shard_begin < lowest) {
            lowest = s->shard_begin;
            threads = s->threads;
        }
        if (!m) {
            m = s;
            s = NULL;
            continue;
        }
        if (!same_solution(m, s)) {
            rc = qrU_error(err, QR_EINPUT, "%s and %s are partials of different "
                           "solutions (scene or options)", paths[0], paths[k]);
            break;
        }
        if (m->paths != s->paths || m->untraced != s->untraced) {
            /* Paths traced at different N stop at different places (walk.c):
               their sums do not add up to any one solution. */
            rc = qrU_error(err, QR_EINPUT, "%s is of N = %" PRIu64 ", %s of N = %"
                           PRIu64 ": partials of different N do not add up to one "
                           "solution; resume the smaller ones to the larger N first",
                           paths[0], m->paths, paths[k], s->paths);
            break;
        }
        /* The sums added (each below 2^126 for all N paths: walk.c's bound). */
        for (size_t e = 0; e < m->nelements + 2 + (size_t)m->nlevels; e++)
            for (int c = 0; c < 3; c++) {
                qrU_sum_add(&m->sums[e][c], s->sums[e][c]);
                if (m->sums[e][c].hi >> 62 && rc == QR_OK)
                    rc = qrU_error(err, QR_EINPUT, "%s: the sums reach 2^126, past what "
                                   "all N paths of one solution can give", paths[k]);
            }
        if (rc != QR_OK) break;
        m->rays += s->rays;
        m->trace_seconds += s->trace_seconds;
        m->build_seconds = fmax(m->build_seconds, s->build_seconds);
        if (s->max_reflections > m->max_reflections) m->max_reflections = s->max_reflections;
        qr_solution_free(s);
        s = NULL;
    }
    if (rc == QR_OK) rc = check_cover(r, n, m->paths, err);
    qr_solution_free(s);
    QR_FREE(r);
    if (rc != QR_OK) {
        qr_solution_free(m);
        return rc;
    }
    m->threads = threads;
    m->state = 0;
    m->shard_begin = 0;
    m->shard_end = m->paths;
    m->replicas = 1;
    QR_FREE(m->stops);  /* the first partial's: of its paths alone */
    m->stops = NULL;
    m->nstops = 0;
    QR_FREE(m->done);
    m->ndone = 0;
    if (!(m->done = QR_MALLOC(sizeof *m->done))) {
        qr_solution_free(m);
        return qrU_error(err, QR_ENOMEM, "out of memory");
    }
    m->done[0][0] = 0;
    m->done[0][1] = m->paths;
    m->ndone = 1;
    qr_solution_resum(m);
    if ((rc = rows_finite(m, paths[0], err)) != QR_OK) {
        qr_solution_free(m);
        return rc;
    }
    *out = m;
    return QR_OK;
}
