/* partial.c - partials and their merge: one solution's paths traced in
   shards (--paths A:B, on other machines or at other times), each kept as
   its integer power sums, and merged into the table a single run writes,
   byte for byte (docs/FORMATS.md, "Partials").

   Why it is exact: path i is a pure function of (scene, N, i), and the
   walk sums powers as integers in a unit fixed by the scene and N alone
   (walk.c), so the sums of disjoint ranges of paths add up to the sums of
   their union whatever the order; the rows are then computed from the
   sums as qmcrad.c computes them. A partial records the scene's hash
   (geometry, materials, textures, and the options that change the paths),
   and what the table's header needs, with every double printed to 17
   digits, so read back exactly. */
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <string.h>

#include "qr_internal.h"

int qr_partial_save(const qr_Solution *sol, const char *path, qr_Error *err)
{
    if (!sol->sums)
        return qrU_error(err, QR_EINPUT, "%s: this solution keeps no sums (a mean "
                         "of replicas): no partial", path);
    qrU_Out o;
    int rc = qrU_out_open(&o, path, err);
    if (rc != QR_OK) return rc;
    FILE *f = o.f;
    const int64_t (*esc)[3] = (const int64_t(*)[3])&sol->sums[sol->nelements];
    fprintf(f, "# qmcrad partial v1\n# scene_hash: %016" PRIx64 "\n# paths: %" PRIu64
               "\n# shard: %" PRIu64 " %" PRIu64 "\n# sequence: %s\n# seed: %" PRIu64
               "\n# walk: %s\n# specular: %d\n# rho_bar: %.17g\n# rays: %" PRIu64
               "\n# trace_seconds: %.17g\n# build_seconds: %.17g\n# threads: %d\n"
               "# elements: %zu\n# untraced_paths: %" PRIu64 "\n# max_reflections: %d\n"
               "# emitted: %.17g %.17g %.17g\n# growth: %.17g\n# power_unit: %.17g\n",
            sol->scene_hash, sol->paths, sol->shard_begin, sol->shard_end,
            qr_sequence_name(sol->sequence), sol->seed, qr_walk_name(sol->walk),
            sol->specular, sol->rho_bar, sol->rays, sol->trace_seconds,
            sol->build_seconds, sol->threads, sol->nelements, sol->untraced,
            sol->max_reflections, sol->emitted[0], sol->emitted[1], sol->emitted[2],
            sol->growth, sol->unit);
    for (int k = 0; k < 2; k++)
        fprintf(f, "# %s: %" PRId64 " %" PRId64 " %" PRId64 "\n",
                k ? "truncated_sum" : "escaped_sum", esc[k][0], esc[k][1], esc[k][2]);
    fprintf(f, "# index tri area Le_r Le_g Le_b rho_r rho_g rho_b sum_r sum_g sum_b\n");
    for (size_t e = 0; e < sol->nelements; e++) {
        const qr_Element *el = &sol->elements[e];
        fprintf(f, "%zu %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %" PRId64 " %"
                   PRId64 " %" PRId64 "\n", e, (int)el->tri, el->area, el->le[0],
                el->le[1], el->le[2], el->rho[0], el->rho[1], el->rho[2],
                sol->sums[e][0], sol->sums[e][1], sol->sums[e][2]);
    }
    return qrU_out_close(&o, err);
}

/* ---- Reading ------------------------------------------------------------------ */

typedef struct Partial {
    qr_Solution *sol;    /* the header, the rows; phi not yet computed */
    const char *name;
} Partial;

static int bad(qr_Error *err, const char *name, int line, const char *what)
{
    return qrU_error(err, QR_EINPUT, "%s:%d: %s (not a qmcrad partial v1?)", name,
                     line, what);
}

/* The value after "# key: " on this line, or NULL. */
static const char *value_of(const char *line, const char *key)
{
    size_t n = strlen(key);
    return !strncmp(line, "# ", 2) && !strncmp(line + 2, key, n) && line[2 + n] == ':'
         ? line + 3 + n : NULL;
}

static int parse_header_line(Partial *p, const char *line, int ln, qr_Error *err)
{
    qr_Solution *s = p->sol;
    const char *v;
    char name[64];
    int64_t *esc = NULL;
    if ((v = value_of(line, "scene_hash"))) {
        if (sscanf(v, " %" SCNx64, &s->scene_hash) != 1) return bad(err, p->name, ln, "bad scene_hash");
    } else if ((v = value_of(line, "paths"))) {
        if (sscanf(v, " %" SCNu64, &s->paths) != 1) return bad(err, p->name, ln, "bad paths");
    } else if ((v = value_of(line, "shard"))) {
        if (sscanf(v, " %" SCNu64 " %" SCNu64, &s->shard_begin, &s->shard_end) != 2)
            return bad(err, p->name, ln, "bad shard");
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
        if (sscanf(v, " %zu", &s->nelements) != 1 || s->nelements > QR_MAX_ELEMENTS)
            return bad(err, p->name, ln, "bad element count");
        s->elements = qrU_calloc(s->nelements + 1, sizeof *s->elements);
        s->sums = qrU_calloc(s->nelements + 2, sizeof *s->sums);
        if (!s->elements || !s->sums)
            return qrU_error(err, QR_ENOMEM, "%s: out of memory", p->name);
    } else if ((v = value_of(line, "untraced_paths"))) {
        if (sscanf(v, " %" SCNu64, &s->untraced) != 1) return bad(err, p->name, ln, "bad untraced_paths");
    } else if ((v = value_of(line, "max_reflections"))) {
        if (sscanf(v, " %d", &s->max_reflections) != 1) return bad(err, p->name, ln, "bad max_reflections");
    } else if ((v = value_of(line, "emitted"))) {
        if (sscanf(v, " %lf %lf %lf", &s->emitted[0], &s->emitted[1], &s->emitted[2]) != 3)
            return bad(err, p->name, ln, "bad emitted");
    } else if ((v = value_of(line, "growth"))) {
        if (sscanf(v, " %lf", &s->growth) != 1) return bad(err, p->name, ln, "bad growth");
    } else if ((v = value_of(line, "power_unit"))) {
        if (sscanf(v, " %lf", &s->unit) != 1 || !(s->unit > 0))
            return bad(err, p->name, ln, "bad power_unit");
    } else if ((v = value_of(line, "escaped_sum")) || (v = value_of(line, "truncated_sum"))) {
        if (!s->sums) return bad(err, p->name, ln, "sums before the element count");
        esc = s->sums[s->nelements + (line[2] == 't')];
        if (sscanf(v, " %" SCNd64 " %" SCNd64 " %" SCNd64, &esc[0], &esc[1], &esc[2]) != 3)
            return bad(err, p->name, ln, "bad sums");
    }
    return QR_OK;
}

static int parse_partial(Partial *p, const char *data, size_t len, qr_Error *err)
{
    size_t row = 0;
    int ln = 0;
    qrU_Locale loc;
    qrU_locale_begin(&loc);
    int rc = QR_OK;
    for (size_t i = 0; i < len && rc == QR_OK;) {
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
        if (ln == 1 && strcmp(line, "# qmcrad partial v1")) {
            rc = bad(err, p->name, ln, "no '# qmcrad partial v1' line");
            break;
        }
        if (line[0] == '#') {
            rc = parse_header_line(p, line, ln, err);
            continue;
        }
        qr_Solution *s = p->sol;
        qr_Element *el = row < s->nelements ? &s->elements[row] : NULL;
        size_t idx;
        int tri, used = 0;
        if (!el || sscanf(line, "%zu %d %lf %lf %lf %lf %lf %lf %lf %" SCNd64 " %" SCNd64
                          " %" SCNd64 "%n", &idx, &tri, &el->area, &el->le[0], &el->le[1],
                          &el->le[2], &el->rho[0], &el->rho[1], &el->rho[2],
                          &s->sums[row][0], &s->sums[row][1], &s->sums[row][2], &used) != 12 ||
            idx != row || line[used]) {
            rc = bad(err, p->name, ln, el ? "malformed row" : "more rows than elements");
            break;
        }
        el->tri = tri;
        row++;
    }
    qrU_locale_end(&loc);
    if (rc == QR_OK && (!p->sol->elements || row != p->sol->nelements))
        rc = bad(err, p->name, ln, "fewer rows than elements");
    return rc;
}

/* ---- Merging ------------------------------------------------------------------- */

/* Whether b is a partial of the solution a is one of. */
static int same_solution(const qr_Solution *a, const qr_Solution *b)
{
    if (a->scene_hash != b->scene_hash || a->paths != b->paths ||
        a->sequence != b->sequence || a->seed != b->seed || a->walk != b->walk ||
        a->specular != b->specular || a->rho_bar != b->rho_bar ||
        a->nelements != b->nelements || a->untraced != b->untraced ||
        a->growth != b->growth || a->unit != b->unit ||
        memcmp(a->emitted, b->emitted, sizeof a->emitted))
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

/* Reads partial k into *sol (NULL first). */
static int read_partial(const char *path, qr_Solution **sol, qr_Error *err)
{
    char *data;
    size_t len;
    *sol = NULL;
    int e = qrU_read(path, 0, 0, &data, &len);
    if (e)
        return qrU_error(err, e == ENOMEM ? QR_ENOMEM : QR_EIO, "%s: cannot read: %s",
                         path, strerror(e));
    Partial p = {qrU_calloc(1, sizeof(qr_Solution)), path};
    int rc = p.sol ? parse_partial(&p, data, len, err)
                   : qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    QR_FREE(data);
    if (rc == QR_OK) *sol = p.sol;
    else qr_solution_free(p.sol);
    return rc;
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
        if ((rc = read_partial(paths[k], &s, err)) != QR_OK) break;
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
                           "solutions (scene, options or N)", paths[0], paths[k]);
            break;
        }
        /* The sums added (each below 2^62 for all N paths: walk.c's bound). */
        for (size_t e = 0; e < m->nelements + 2; e++)
            for (int c = 0; c < 3; c++) m->sums[e][c] += s->sums[e][c];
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
    m->shard_begin = 0;
    m->shard_end = m->paths;
    m->replicas = 1;
    qr_solution_resum(m);
    *out = m;
    return QR_OK;
}
