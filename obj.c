/* obj.c - the scene loader: Wavefront OBJ geometry and MTL materials.

   The parser works on a memory buffer; files named by `mtllib` are read
   through a qr_ReadFn, so the whole loader runs without a disk in tests.
   OBJ: v, vt, f (v, v/vt, v//vn, v/vt/vn; negative indices count back
   from the last vertex), polygons fanned in order (v0,v1,v2), (v0,v2,v3),
   ...; usemtl, mtllib (relative to the OBJ's folder, several names), call
   (another OBJ file's statements in place); vn, o, g, s, l, p accepted and
   ignored. MTL: newmtl, Kd, Ke, map_Kd and map_Ke (options -s, -o, -clamp;
   the texture decoded by texture.c), and Ka Ks Ns Ni d Tr Tf illum and
   the other map_* accepted (Ks Ns Ni d Tr kept). Both: # comments, blank
   lines, CRLF, statements indented by tabs or spaces; any file may be
   gzipped.

   Every error names "file:line:" and stops the load; the scene is then
   freed and *out left NULL. Warnings (unknown statements, missing textures,
   zero-area triangles) are collected in scene->warnings. What a valid
   value is (a coordinate, Kd, Ke) is scene.c's rule, shared with scenes
   built from arrays; numbers are read in the "C" locale, so a host that
   set a German one still reads "0.5". */
/* realpath: POSIX.1-2008 with the X/Open extensions. */
#ifndef _XOPEN_SOURCE
#define _XOPEN_SOURCE 700
#endif
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "qr_internal.h"

#define MAX_TOKENS_PER_LINE 64  /* for statements other than f */
#define MAX_CALL_DEPTH 8        /* OBJ call statements nested */

/* Warnings come one per kind and file, then a count (warn_kind). */
enum { W_UNKNOWN, W_TEXTURE, W_REDEFINED, W_MAPOPT, W_KINDS };

typedef struct Parser {
    const char *file;            /* name for messages */
    int line;
    qr_Scene *scene;
    qr_Error *err;
    size_t vcap, tcap, mcap, wlen, wcap, fcap, vtcap, uvcap, xcap;
    int material;                /* current usemtl, -1: the default */
    int default_material;        /* index of "(default)", -1 until used */
    long wcount[W_KINDS];        /* warnings of each kind in this file */
    int oom;                     /* a warning could not be stored */
    int32_t *mhash;              /* material index + 1 by name, 0: free */
    size_t mhcap;                /* a power of two, at least 2 nmaterials */
    char **unusable;             /* textures refused, each read once */
    size_t nunusable, ucap;
} Parser;

/* ---- Small helpers ------------------------------------------------------ */

/* Bytes that are not printable ASCII (control codes, non-UTF-8 input) are
   shown as '?', so that a message is always one clean line. */
static void printable(char *s)
{
    for (; *s; s++)
        if ((unsigned char)*s < 0x20 || (unsigned char)*s > 0x7e) *s = '?';
}

static int fail(Parser *p, int code, const char *fmt, ...)
{
    char msg[600];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    printable(msg);
    return qrU_error(p->err, code, "%s:%d: %s", p->file, p->line, msg);
}

static int nomem(Parser *p)
{
    return fail(p, QR_ENOMEM, "out of memory");
}

static void vwarn(Parser *p, const char *fmt, va_list ap)
{
    char msg[5200];
    int n = p->line > 0 ? snprintf(msg, sizeof msg, "%s:%d: ", p->file, p->line)
                        : snprintf(msg, sizeof msg, "%s: ", p->file);
    if (n < 0 || (size_t)n >= sizeof msg) n = 0;
    vsnprintf(msg + n, sizeof msg - (size_t)n, fmt, ap);
    printable(msg);
    size_t len = strlen(msg);
    qr_Scene *s = p->scene;
    if (p->wlen + len + 2 > p->wcap) {
        size_t cap = (p->wlen + len + 2) * 2;
        char *w = QR_REALLOC(s->warnings, cap);
        if (!w) {
            p->oom = 1;  /* reported when the load ends */
            return;
        }
        s->warnings = w;
        p->wcap = cap;
    }
    memcpy(s->warnings + p->wlen, msg, len);
    p->wlen += len;
    s->warnings[p->wlen++] = '\n';
    s->warnings[p->wlen] = 0;
}

static void warn(Parser *p, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vwarn(p, fmt, ap);
    va_end(ap);
}

/* The first warning of its kind in a file is given; the others are
   counted, and lines_end gives the count when the file ends, so that a
   file of 10^6 unknown statements makes two lines, not 10^6. */
static void warn_kind(Parser *p, int kind, const char *fmt, ...)
{
    if (p->wcount[kind]++ > 0) return;
    va_list ap;
    va_start(ap, fmt);
    vwarn(p, fmt, ap);
    va_end(ap);
}

/* Grows *a to hold n + 1 items of size sz; doubling keeps pushes O(1). */
static int grow(void **a, size_t *cap, size_t n, size_t sz)
{
    if (n < *cap) return 0;
    size_t c = *cap ? *cap * 2 : 64;
    if (c > SIZE_MAX / sz) return -1;
    void *b = QR_REALLOC(*a, c * sz);
    if (!b) return -1;
    *a = b;
    *cap = c;
    return 0;
}

/* "a.obj" under "dir/": one string from QR_MALLOC, or NULL. */
static char *join(const char *dir, const char *name)
{
    size_t a = strlen(dir), b = strlen(name);
    char *s = QR_MALLOC(a + b + 1);
    if (s) {
        memcpy(s, dir, a);
        memcpy(s + a, name, b + 1);
    }
    return s;
}

/* Notes a file the scene was read from (scene->files); 1 if it was there
   already, 0 if added, -1 out of memory. */
static int note_file(Parser *p, const char *path)
{
    qr_Scene *s = p->scene;
    for (size_t k = 0; k < s->nfiles; k++)
        if (!strcmp(s->files[k], path)) return 1;
    char *copy = join("", path);
    if (!copy || grow((void **)&s->files, &p->fcap, s->nfiles, sizeof *s->files)) {
        QR_FREE(copy);
        return -1;
    }
    s->files[s->nfiles++] = copy;
    return 0;
}


/* C's white space within a line: ' ', '\t', '\v', '\f' (the line ends
   are gone by now), whatever the locale's isspace says. */
static int blank(char c)
{
    return c == ' ' || c == '\t' || c == '\v' || c == '\f';
}

/* Splits a line into whitespace-separated tokens in place. */
static int tokenize(char *s, char **tok, int max)
{
    int n = 0;
    for (;;) {
        while (blank(*s)) s++;
        if (!*s) return n;
        if (n == max) return n + 1;  /* too many: the caller complains */
        tok[n++] = s;
        while (*s && !blank(*s)) s++;
        if (*s) *s++ = 0;
    }
}

static int parse_number(Parser *p, const char *s, double *x)
{
    if (qrU_decimal(s, x) == 0) return QR_OK;  /* finite, strtod's bits */
    char *end;
    errno = 0;
    *x = strtod(s, &end);
    if (end == s || *end)
        return fail(p, QR_EINPUT, "malformed number '%.40s'", s);
    if (!isfinite(*x))
        return fail(p, QR_EINPUT, "number '%.40s' is not finite", s);
    return QR_OK;
}

/* Reads count numbers from tok[1..]; the statement may give 1 (grey) when
   one_ok, else exactly count. */
static int parse_numbers(Parser *p, char **tok, int ntok, double *x,
                         int count, int one_ok)
{
    int n = ntok - 1;
    if (!(n == count || (one_ok && n == 1)))
        return fail(p, QR_EINPUT, "'%.40s' takes %d numbers, found %d", tok[0],
                    count, n);
    for (int k = 0; k < n; k++) {
        int rc = parse_number(p, tok[1 + k], &x[k]);
        if (rc) return rc;
    }
    for (int k = n; k < count; k++) x[k] = x[0];
    return QR_OK;
}

/* After a file: the count of the warnings of each kind given once. */
static void warn_counts(Parser *p)
{
    static const char *const what[W_KINDS] = {
        "unknown statements", "textures not used", "materials defined again",
        "texture options ignored"};
    int line = p->line;
    p->line = 0;
    for (int k = 0; k < W_KINDS; k++)
        if (p->wcount[k] > 1)
            warn(p, "%ld more %s (each warned about once a file)",
                 p->wcount[k] - 1, what[k]);
    p->line = line;
}

/* The lines of a text that may arrive in pieces (a buffer whole, or a
   gzip member as it is inflated: lines_feed), each given to fn NUL-
   terminated with its comment cut. A line ends at "\n", "\r\n" or a lone
   "\r"; a UTF-8 byte-order mark at the start is skipped. Memory: the
   longest line, at most QR_MAX_LINE. */
typedef struct Lines {
    Parser *p;
    int (*fn)(Parser *, char *, void *);
    void *ud;
    char *line;
    size_t n, cap;           /* the line so far */
    int cr;                  /* the last piece ended with "\r" */
    int rc;                  /* QR_OK, or the first failure */
    long outer[W_KINDS];     /* the warning counts of the file that named this one */
} Lines;

static int lines_begin(Lines *ln, Parser *p, int (*fn)(Parser *, char *, void *), void *ud)
{
    memset(ln, 0, sizeof *ln);
    ln->p = p;
    ln->fn = fn;
    ln->ud = ud;
    ln->cap = 256;
    memcpy(ln->outer, p->wcount, sizeof ln->outer);
    memset(p->wcount, 0, sizeof p->wcount);
    p->line = 0;
    if (!(ln->line = QR_MALLOC(ln->cap))) return ln->rc = nomem(p);
    return QR_OK;
}

/* The line at hand is complete: to fn. */
static void line_done(Lines *ln)
{
    Parser *p = ln->p;
    char *l = ln->line;
    size_t n = ln->n;
    p->line++;
    l[n] = 0;
    if (p->line == 1 && n >= 3 && !memcmp(l, "\xEF\xBB\xBF", 3)) l += 3, n -= 3;
    for (size_t k = 0; k < n; k++)
        if (l[k] == '#' || l[k] == 0) {
            l[k] = 0;
            break;
        }
    ln->n = 0;
    ln->rc = ln->fn(p, l, ln->ud);
}

/* The next piece of the text: QR_OK, or the failure (then and later). */
static int lines_feed(Lines *ln, const char *b, size_t len)
{
    size_t i = 0;
    if (ln->cr && len > 0 && b[0] == '\n') i = 1;  /* "\r\n" across pieces */
    ln->cr = 0;
    while (i < len && ln->rc == QR_OK) {
        size_t j = i;
        while (j < len && b[j] != '\n' && b[j] != '\r') j++;
        if (j - i > (size_t)QR_MAX_LINE - ln->n) {
            ln->p->line++;
            return ln->rc = fail(ln->p, QR_EINPUT, "a line longer than %d bytes (the limit)",
                                 QR_MAX_LINE);
        }
        if (ln->n + (j - i) + 1 > ln->cap) {
            size_t cap = 2 * ln->cap > ln->n + (j - i) + 1 ? 2 * ln->cap : ln->n + (j - i) + 1;
            char *l = QR_REALLOC(ln->line, cap);
            if (!l) return ln->rc = nomem(ln->p);
            ln->line = l;
            ln->cap = cap;
        }
        memcpy(ln->line + ln->n, b + i, j - i);
        ln->n += j - i;
        if (j == len) break;  /* the line goes on in the next piece */
        line_done(ln);
        if (b[j] == '\r' && j + 1 == len) ln->cr = 1;
        i = j + 1 + (b[j] == '\r' && j + 1 < len && b[j + 1] == '\n');
    }
    return ln->rc;
}

/* The end of the text: its last line, if it had no end, to fn; the
   warning counts. Returns what the text's lines came to. */
static int lines_end(Lines *ln)
{
    if (ln->rc == QR_OK && ln->n > 0) line_done(ln);
    QR_FREE(ln->line);
    ln->line = NULL;
    if (ln->rc == QR_OK) warn_counts(ln->p);
    memcpy(ln->p->wcount, ln->outer, sizeof ln->outer);
    return ln->rc;
}

/* Where a file's text comes from: a buffer whole (gz 0), or gzip data
   inflated as it is parsed. */
typedef struct Text {
    const char *data;
    size_t len;
    int gz;
} Text;

static int gz_piece(void *ud, const unsigned char *b, size_t n)
{
    return lines_feed(ud, (const char *)b, n);
}

/* The text into ln's lines; a gzip failure is ln's (and its message). */
static void feed_text(Lines *ln, const Text *t)
{
    if (!t->gz) {
        lines_feed(ln, t->data, t->len);
        return;
    }
    const char *why;
    int rc = qrZ_gunzip_piped((const unsigned char *)t->data, t->len, QR_MAX_UNZIPPED, gz_piece,
                              ln, &why);
    const char *name = ln->p->file;
    if (rc == QR_ENOMEM) ln->rc = nomem(ln->p);
    else if (rc == QR_EINPUT && strstr(why, "expands"))
        ln->rc = qrU_error(ln->p->err, QR_EINPUT, "%s: not readable gzip data: %s (%zu bytes)",
                           name, why, (size_t)QR_MAX_UNZIPPED);
    else if (rc == QR_EINPUT)
        ln->rc = qrU_error(ln->p->err, QR_EINPUT, "%s: not readable gzip data: %s", name, why);
}

static void warn_unknown(Parser *p, const char *kw)
{
    warn_kind(p, W_UNKNOWN, "unknown statement '%.40s' ignored", kw);
}

/* ---- MTL ----------------------------------------------------------------- */

typedef struct MtlState {
    const char *dir;     /* folder of the OBJ, for texture paths */
    qr_ReadFn read;
    void *ud;
    int current;         /* material being defined, -1 before newmtl */
} MtlState;

/* Material names by open addressing on their hash (qrU_hash), so that a
   usemtl costs O(1) whatever the count of materials. The slot of name:
   where it is, or the free one where it would go. */
static size_t material_slot(const Parser *p, const char *name)
{
    size_t k = (size_t)qrU_hash(name, strlen(name)) & (p->mhcap - 1);
    while (p->mhash[k] &&
           strcmp(p->scene->materials[p->mhash[k] - 1].name, name))
        k = (k + 1) & (p->mhcap - 1);
    return k;
}

static int find_material(const Parser *p, const char *name)
{
    return p->mhcap ? p->mhash[material_slot(p, name)] - 1 : -1;
}

/* Rebuilds the table at twice the material count or more. */
static int rehash(Parser *p)
{
    size_t cap = 64;
    while (cap < 2 * (p->scene->nmaterials + 1)) cap *= 2;
    if (cap <= p->mhcap) return 0;
    int32_t *h = qrU_calloc(cap, sizeof *h);
    if (!h) return -1;
    QR_FREE(p->mhash);
    p->mhash = h;
    p->mhcap = cap;
    for (size_t m = 0; m < p->scene->nmaterials; m++)
        p->mhash[material_slot(p, p->scene->materials[m].name)] = (int32_t)m + 1;
    return 0;
}

static int add_material(Parser *p, const char *name, int *index)
{
    qr_Scene *s = p->scene;
    if (s->nmaterials >= INT32_MAX - 1 ||
        grow((void **)&s->materials, &p->mcap, s->nmaterials,
             sizeof *s->materials) || rehash(p))
        return nomem(p);
    qrS_material_init(&s->materials[s->nmaterials], name);
    *index = (int)s->nmaterials++;
    p->mhash[material_slot(p, name)] = (int32_t)*index + 1;
    return QR_OK;
}

/* A name that leaves the scene's folder: absolute, or with a ".." part. */
static int outside(const char *name)
{
    if (name[0] == '/' || name[0] == '\\') return 1;
    for (const char *s = name; *s;) {
        size_t n = strcspn(s, "/\\");
        if (n == 2 && s[0] == '.' && s[1] == '.') return 1;
        s += n;
        if (*s) s++;
    }
    return 0;
}

/* qr_scene_load's reader (below) and its state: the scene's folder, what
   kind of file is asked for (mode), and the file read instead of the one named, if it was not found as written
   (windows_name; from QR_MALLOC, for the caller's warning). */
enum { READ_TEXT, READ_IMAGE, READ_GZIP };  /* Inside.mode */
typedef struct Inside {
    const char *root;
    int mode;                /* READ_TEXT (an MTL: inflated whole), READ_IMAGE
                                (no line limit), READ_GZIP (a called OBJ: gzip
                                data as it is, inflated as it is parsed) */
    char *used;
} Inside;
static int read_inside(void *ud, const char *path, char **data, size_t *len);
static int warn_used(Parser *p, qr_ReadFn read, void *ud, const char *what,
                     const char *name);

/* Reads a texture file through the scene's reader: the loader's own one
   without its line limit (an image has no lines), any other as it is. */
static int binary_read(MtlState *st, const char *path, char **data, size_t *len)
{
    if (st->read != read_inside) return st->read(st->ud, path, data, len);
    Inside *in = st->ud;
    in->mode = READ_IMAGE;
    int e = read_inside(in, path, data, len);
    in->mode = READ_TEXT;
    return e;
}

/* The options of a map statement before its file name (the MTL
   specification's -blendu on, -s u v w, ...): -s, -o and -clamp are
   honoured, the others skipped with one warning a file. Returns the index
   of the first token of the file name, or -1 after a failure. */
static int map_options(Parser *p, char **tok, int n, qr_TexMap *map)
{
    static const struct { const char *name; int args; } skipped[] = {
        {"-blendu", 1}, {"-blendv", 1}, {"-bm", 1}, {"-boost", 1}, {"-cc", 1},
        {"-imfchan", 1}, {"-mm", 2}, {"-t", 3}, {"-texres", 1}, {"-type", 1}};
    int k = 1;
    while (k < n - 1 && tok[k][0] == '-') {
        const char *o = tok[k];
        if (!strcmp(o, "-s") || !strcmp(o, "-o")) {
            /* u, and v and w if given (w is for 3D textures: unused). */
            double *dst = o[1] == 's' ? map->s : map->o;
            int got = 0;
            char *end;
            while (got < 3 && k + 1 + got < n - 1) {
                double x = strtod(tok[k + 1 + got], &end);
                if (*end || end == tok[k + 1 + got]) break;
                if (!isfinite(x) || fabs(x) > 1e9)
                    return fail(p, QR_EINPUT, "%s %.40s: not a finite number "
                                "(up to 1e9)", o, tok[k + 1 + got]), -1;
                dst[got++] = x;
            }
            if (got == 0)
                return fail(p, QR_EINPUT, "%s takes 1 to 3 numbers", o), -1;
            k += 1 + got;
        } else if (!strcmp(o, "-clamp")) {
            if (strcmp(tok[k + 1], "on") && strcmp(tok[k + 1], "off"))
                return fail(p, QR_EINPUT, "-clamp takes on or off"), -1;
            map->clamp = !strcmp(tok[k + 1], "on");
            k += 2;
        } else {
            int args = -1;
            for (size_t i = 0; i < sizeof skipped / sizeof *skipped; i++)
                if (!strcmp(o, skipped[i].name)) args = skipped[i].args;
            if (args < 0)
                return fail(p, QR_EINPUT, "unknown texture option '%.40s'", o), -1;
            warn_kind(p, W_MAPOPT, "texture option %s ignored (qmcrad honours "
                      "-s, -o and -clamp)", o);
            k += 1 + args;
        }
    }
    if (k > n - 1)
        return fail(p, QR_EINPUT, "'%.40s' names no file after its options",
                    tok[0]), -1;
    return k;
}

/* Decodes the texture file at path into the scene's list (once a path) and
   sets *index to 1 + its place; 0 and a warning naming the reason if it
   cannot be used. */
static int add_texture(Parser *p, MtlState *st, const char *path,
                       const char *file, int emitter, int32_t *index)
{
    qr_Scene *s = p->scene;
    *index = 0;
    for (size_t k = 0; k < s->ntextures; k++)
        if (!strcmp(s->textures[k].file, file)) {
            char msg[200];
            if (qrS_check_texture(&s->textures[k], emitter, msg, sizeof msg)) {
                warn_kind(p, W_TEXTURE, "texture '%.200s': %s; the plain %s is "
                          "used", file, msg, emitter ? "Ke" : "Kd");
                return QR_OK;
            }
            *index = (int32_t)k + 1;
            return QR_OK;
        }
    for (size_t k = 0; k < p->nunusable; k++)
        if (!strcmp(p->unusable[k], file)) {
            warn_kind(p, W_TEXTURE, "texture '%.200s': not usable (above); the "
                      "plain %s is used", file, emitter ? "Ke" : "Kd");
            return QR_OK;
        }
    char *data = NULL;
    size_t len = 0;
    int e = outside(file) ? QR_READ_OUTSIDE : st->read ? binary_read(st, path, &data, &len) : ENOENT;
    if (e == 0 && warn_used(p, st->read, st->ud, "texture", file) != QR_OK) {
        QR_FREE(data);
        return QR_ENOMEM;
    }
    if (e == ENOMEM) return nomem(p);
    const char *why = e ? qrU_read_error(e) : NULL;
    qr_Texture t;
    int rc = e ? QR_EINPUT : qrT_decode(&t, (unsigned char *)data, len, &why);
    QR_FREE(data);
    if (rc == QR_ENOMEM) return nomem(p);
    char msg[200];
    if (rc == QR_OK && qrS_check_texture(&t, emitter, msg, sizeof msg)) {
        qrT_free(&t);
        why = msg;
        rc = QR_EINPUT;
    }
    if (rc != QR_OK) {
        warn_kind(p, W_TEXTURE, "texture '%.200s': %s; the plain %s is used",
                  file, why, emitter ? "Ke" : "Kd");
        /* Remembered, so that the next material naming it reads nothing;
           a texel range wrong for one use may suit the other, so only
           files that do not decode. */
        if (why == msg) return QR_OK;
        char *copy = join("", file);
        if (!copy || grow((void **)&p->unusable, &p->ucap, p->nunusable,
                          sizeof *p->unusable)) {
            QR_FREE(copy);
            return nomem(p);
        }
        p->unusable[p->nunusable++] = copy;
        return QR_OK;
    }
    if (grow((void **)&s->textures, &p->xcap, s->ntextures, sizeof *s->textures)) {
        qrT_free(&t);
        return nomem(p);
    }
    snprintf(t.file, sizeof t.file, "%s", file);
    s->textures[s->ntextures++] = t;
    *index = (int32_t)s->ntextures;
    return QR_OK;
}

/* map_Kd or map_Ke [options] file: the texture read, decoded and checked,
   or a warning and the plain value. */
static int texture_map(Parser *p, MtlState *st, char **tok, int n,
                       qr_Material *m, int emitter)
{
    if (n < 2) return fail(p, QR_EINPUT, "'%.40s' names no file", tok[0]);
    qr_TexMap map = {0, {0, 0, 0}, {1, 1, 1}, 0};
    int first = map_options(p, tok, n, &map);
    if (first < 0) return QR_EINPUT;
    /* A name with spaces comes as several tokens: joined by one space. */
    char file[256];
    size_t len = 0;
    for (int k = first; k < n; k++) {
        size_t t = strlen(tok[k]);
        if (len + t + (k > first) >= sizeof file)
            return fail(p, QR_EINPUT, "texture file name too long");
        if (k > first) file[len++] = ' ';
        memcpy(file + len, tok[k], t + 1);
        len += t;
    }
    char *path = join(st->dir, file);
    if (!path || note_file(p, path) < 0) {
        QR_FREE(path);
        return nomem(p);
    }
    int rc = add_texture(p, st, path, file, emitter, &map.texture);
    QR_FREE(path);
    if (rc) return rc;
    if (map.texture)
        snprintf(emitter ? m->map_ke : m->map_kd, sizeof m->map_kd, "%s", file);
    if (emitter) m->ke_map = map;
    else m->kd_map = map;
    return QR_OK;
}

static int mtl_line(Parser *p, char *line, void *ud)
{
    MtlState *st = ud;
    char *tok[MAX_TOKENS_PER_LINE];
    int n = tokenize(line, tok, MAX_TOKENS_PER_LINE);
    if (n == 0) return QR_OK;
    if (n > MAX_TOKENS_PER_LINE)
        return fail(p, QR_EINPUT, "too many values for '%.40s'", tok[0]);
    const char *kw = tok[0];
    if (!strcmp(kw, "newmtl")) {
        if (n != 2) return fail(p, QR_EINPUT, "newmtl takes one name");
        if (strlen(tok[1]) >= sizeof p->scene->materials[0].name)
            return fail(p, QR_EINPUT, "material name too long");
        int k = find_material(p, tok[1]);
        if (k >= 0) {
            warn_kind(p, W_REDEFINED, "material '%.40s' defined again; this "
                      "definition is used", tok[1]);
            qrS_material_init(&p->scene->materials[k], tok[1]);
            st->current = k;
            return QR_OK;
        }
        return add_material(p, tok[1], &st->current);
    }
    if (st->current < 0)
        return fail(p, QR_EINPUT, "'%.40s' before any newmtl", kw);
    qr_Material *m = &p->scene->materials[st->current];
    double v[3];
    char msg[200];
    int rc;
    if (!strcmp(kw, "Kd")) {
        if ((rc = parse_numbers(p, tok, n, m->kd, 3, 1))) return rc;
        if (qrS_check_kd(m->kd, msg, sizeof msg))
            return fail(p, QR_EINPUT, "%s", msg);
    } else if (!strcmp(kw, "Ke")) {
        if ((rc = parse_numbers(p, tok, n, m->ke, 3, 1))) return rc;
        if (qrS_check_ke(m->ke, msg, sizeof msg))
            return fail(p, QR_EINPUT, "%s", msg);
    } else if (!strcmp(kw, "Ks")) {
        if ((rc = parse_numbers(p, tok, n, m->ks, 3, 1))) return rc;
        if (qrS_check_ks(m->ks, msg, sizeof msg))
            return fail(p, QR_EINPUT, "%s", msg);
    } else if (!strcmp(kw, "Ka") || !strcmp(kw, "Tf")) {
        return parse_numbers(p, tok, n, v, 3, 1);
    } else if (!strcmp(kw, "Ns") || !strcmp(kw, "Ni") || !strcmp(kw, "d") ||
               !strcmp(kw, "Tr")) {
        double *dst = kw[0] == 'N' ? (kw[1] == 's' ? &m->ns : &m->ni)
                    : kw[0] == 'd' ? &m->d : &m->tr;
        return parse_numbers(p, tok, n, dst, 1, 0);
    } else if (!strcmp(kw, "illum")) {
        if ((rc = parse_numbers(p, tok, n, v, 1, 0))) return rc;
        if (v[0] != floor(v[0]) || v[0] < 0 || v[0] > 10)
            return fail(p, QR_EINPUT, "illum %.40s is not a model 0 .. 10", tok[1]);
        m->illum = (int)v[0];
    } else if (!strcmp(kw, "map_Kd") || !strcmp(kw, "map_Ke")) {
        int emitter = kw[5] == 'e';
        return texture_map(p, st, tok, n, m, emitter);
    } else if (!strncmp(kw, "map_", 4) || !strcmp(kw, "bump") ||
               !strcmp(kw, "disp") || !strcmp(kw, "decal") ||
               !strcmp(kw, "refl")) {
        /* Maps the walk has no use for (Ks, Ns, bump, ...): accepted. */
        if (n < 2) return fail(p, QR_EINPUT, "'%.40s' names no file", kw);
    } else {
        warn_unknown(p, kw);
    }
    return QR_OK;
}

/* Reads the file name (relative to dir) that a statement names, as what
   ("material library", "called file"): 0 with *path and *data from
   QR_MALLOC; or the failure, reported. seen: 1 if it had been read before
   (nothing read then), with once set. */
static int read_named(Parser *p, const char *dir, const char *name,
                      const char *what, qr_ReadFn read, void *ud, int once,
                      char **path, char **data, size_t *len, int *seen)
{
    *data = NULL;
    *len = 0;
    *seen = 0;
    if (outside(name))
        return fail(p, QR_EINPUT, "%s '%.200s' is outside the scene's folder",
                    what, name);
    *path = join(dir, name);
    int noted = *path ? note_file(p, *path) : -1;
    if (noted < 0 || (noted == 1 && once)) {
        QR_FREE(*path);
        *seen = noted == 1;
        return noted < 0 ? nomem(p) : QR_OK;
    }
    int e = read ? read(ud, *path, data, len) : ENOENT;
    if (e == 0) {
        int rc = warn_used(p, read, ud, what, name);
        if (rc != QR_OK) {
            QR_FREE(*data);
            QR_FREE(*path);
            *data = NULL;
        }
        return rc;
    }
    int rc = e == ENOMEM ? nomem(p)
           : e == QR_READ_OUTSIDE
           ? fail(p, QR_EINPUT, "%s '%.200s' is outside the scene's folder",
                  what, name)
           : fail(p, QR_EIO, "cannot read %s '%s': %s", what, *path,
                  qrU_read_error(e));
    QR_FREE(*path);
    return rc;
}

/* Parses data as the lines of file path with fn (gzip data, known by its
   magic, inflated as it is parsed), then goes back to the file and line it
   was named at. */
static int parse_named(Parser *p, const char *path, const char *data,
                       size_t len, int (*fn)(Parser *, char *, void *), void *st)
{
    const char *file = p->file;
    int line = p->line;
    p->file = path;
    Text text = {data, len, len >= 2 && (unsigned char)data[0] == 0x1f &&
                            (unsigned char)data[1] == 0x8b};
    Lines ln;
    if (lines_begin(&ln, p, fn, st) == QR_OK) feed_text(&ln, &text);
    int rc = lines_end(&ln);
    p->file = file;
    p->line = line;
    return rc;
}

/* Reads and parses the MTL file name (relative to dir), once: a second
   mtllib of the same file reads nothing. */
static int load_mtl(Parser *p, const char *dir, const char *name,
                    qr_ReadFn read, void *ud)
{
    char *path, *data;
    size_t len;
    int seen;
    /* The scene naming itself would be read once (as the scene) and its
       materials then be missing at usemtl: say so here. */
    char *self = join(dir, name);
    if (!self) return nomem(p);
    int is_scene = p->scene->nfiles && !strcmp(self, p->scene->files[0]);
    QR_FREE(self);
    if (is_scene)
        return fail(p, QR_EINPUT, "mtllib '%.200s' names the scene itself, not a "
                    "material library", name);
    int rc = read_named(p, dir, name, "material library", read, ud, 1, &path,
                        &data, &len, &seen);
    if (rc || seen) return rc;
    MtlState st = {dir, read, ud, -1};
    rc = parse_named(p, path, data, len, mtl_line, &st);
    QR_FREE(data);
    QR_FREE(path);
    return rc;
}

/* ---- OBJ ------------------------------------------------------------------ */

typedef struct ObjState {
    const char *dir;
    qr_ReadFn read;
    void *ud;
    int32_t *face;     /* vertex indices of the face being read */
    int32_t *uv;       /* and its texture coordinates, -1: none */
    size_t fcap, uvcap;
    int depth;         /* of nested calls */
} ObjState;

/* OBJ index i (1-based, or negative counting back from the last of n) to
   a 0-based one in *k: 0, or -1 if it is out of range. */
static int obj_index(long long i, long long n, long long *k)
{
    *k = i > 0 ? i - 1 : n + i;
    return errno == ERANGE || *k < 0 || *k >= n ? -1 : 0;
}

/* One corner "v", "v/vt", "v//vn" or "v/vt/vn" to a 0-based vertex and
   texture coordinate (-1 if none). The normal is not used. */
static int parse_corner(Parser *p, const char *s, int32_t *v, int32_t *vt)
{
    char *end;
    int slashes = 0;
    for (const char *c = s; *c; c++) {
        slashes += *c == '/';
        if ((*c < '0' || *c > '9') && *c != '/' && *c != '-')
            return fail(p, QR_EINPUT, "malformed face corner '%.40s'", s);
    }
    errno = 0;
    long long i = strtoll(s, &end, 10), k;
    if (end == s || (*end && *end != '/') || slashes > 2)  /* v/vt/vn at most */
        return fail(p, QR_EINPUT, "malformed face corner '%.40s'", s);
    if (i == 0)
        return fail(p, QR_EINPUT, "vertex index 0 (OBJ indices start at 1)");
    long long nv = (long long)p->scene->nvertices;
    if (obj_index(i, nv, &k))
        return fail(p, QR_EINPUT,
                    "vertex index %.40s out of range (%lld vertices so far)",
                    s, nv);
    *v = (int32_t)k;
    *vt = -1;
    if (*end == '/' && end[1] != '/' && end[1]) {
        const char *t = end + 1;
        long long nt = (long long)p->scene->ntexcoords;
        errno = 0;
        i = strtoll(t, &end, 10);
        if (end == t || (*end && *end != '/'))
            return fail(p, QR_EINPUT, "malformed face corner '%.40s'", s);
        if (i == 0 || obj_index(i, nt, &k))
            return fail(p, QR_EINPUT, "texture coordinate index in '%.40s' out "
                        "of range (%lld vt so far)", s, nt);
        *vt = (int32_t)k;
    }
    return QR_OK;
}

/* The texture coordinates of the triangles, once a face has them: the
   array made (-1 for the triangles before) and kept as long as the
   triangles'. */
static int uv_reserve(Parser *p)
{
    qr_Scene *s = p->scene;
    if (p->uvcap >= p->tcap) return QR_OK;
    int32_t (*a)[3] = QR_REALLOC(s->tri_uv, p->tcap * sizeof *a);
    if (!a) return -1;
    for (size_t t = s->tri_uv ? p->uvcap : 0; t < p->tcap; t++)
        a[t][0] = a[t][1] = a[t][2] = -1;
    s->tri_uv = a;
    p->uvcap = p->tcap;
    return QR_OK;
}

static int obj_face(Parser *p, char *line, ObjState *st)
{
    qr_Scene *s = p->scene;
    size_t n = 0;
    int textured = 1;
    char *c = line;
    for (;;) {
        while (blank(*c)) c++;
        if (!*c) break;
        char *tok = c;
        while (*c && !blank(*c)) c++;
        if (*c) *c++ = 0;
        if (grow((void **)&st->face, &st->fcap, n, sizeof *st->face) ||
            grow((void **)&st->uv, &st->uvcap, n, sizeof *st->uv))
            return nomem(p);
        int rc = parse_corner(p, tok, &st->face[n], &st->uv[n]);
        if (rc) return rc;
        textured &= st->uv[n] >= 0;
        n++;
    }
    if (n < 3)
        return fail(p, QR_EINPUT, "face with %zu vertices (3 or more needed)",
                    n);
    if (s->ntriangles + (n - 2) > QR_MAX_TRIANGLES)
        return fail(p, QR_EINPUT, "more than %d triangles", QR_MAX_TRIANGLES);
    int mat = p->material;
    if (mat < 0) {
        if (p->default_material < 0) {
            int rc = add_material(p, "(default)", &p->default_material);
            if (rc) return rc;
        }
        mat = p->default_material;
    }
    for (size_t k = 1; k + 1 < n; k++) {
        if (grow((void **)&s->triangles, &p->tcap, s->ntriangles,
                 sizeof *s->triangles) ||
            ((textured || s->tri_uv) && uv_reserve(p)))
            return nomem(p);
        size_t at = s->ntriangles++;
        qr_Triangle *t = &s->triangles[at];
        t->v[0] = st->face[0];
        t->v[1] = st->face[k];
        t->v[2] = st->face[k + 1];
        t->material = mat;
        if (textured) {
            /* A face with some corners lacking vt has none. */
            s->tri_uv[at][0] = st->uv[0];
            s->tri_uv[at][1] = st->uv[k];
            s->tri_uv[at][2] = st->uv[k + 1];
        }
    }
    return QR_OK;
}

/* "vt u [v [w]]": v defaults to 0, w (3D textures) is not used. */
static int obj_texcoord(Parser *p, char **tok, int n)
{
    qr_Scene *s = p->scene;
    if (n < 2 || n > 4)
        return fail(p, QR_EINPUT, "'vt' takes 1 to 3 numbers, found %d", n - 1);
    if (s->ntexcoords >= QR_MAX_VERTICES)
        return fail(p, QR_EINPUT, "more than %d vt", QR_MAX_VERTICES);
    if (grow((void **)&s->texcoords, &p->vtcap, s->ntexcoords, sizeof *s->texcoords))
        return nomem(p);
    double uv[3] = {0, 0, 0};
    for (int k = 1; k < n; k++) {
        int rc = parse_number(p, tok[k], &uv[k - 1]);
        if (rc) return rc;
        if (fabs(uv[k - 1]) > 1e9)
            return fail(p, QR_EINPUT, "texture coordinate %.40s beyond 1e9", tok[k]);
    }
    s->texcoords[s->ntexcoords][0] = uv[0];
    s->texcoords[s->ntexcoords][1] = uv[1];
    s->ntexcoords++;
    return QR_OK;
}

static int obj_line(Parser *p, char *line, void *ud);

/* "call file": the OBJ statements of file (gzipped or not, from the
   scene's folder) as if they stood here, its vertices numbered on from
   the ones before, as the OBJ specification has it; nested at most
   MAX_CALL_DEPTH deep (a file that calls itself stops there). */
static int obj_call(Parser *p, ObjState *st, char **tok, int n)
{
    if (n != 2) return fail(p, QR_EINPUT, "call takes one file name (no arguments)");
    if (st->depth >= MAX_CALL_DEPTH)
        return fail(p, QR_EINPUT, "calls nested more than %d deep (a file "
                    "that calls itself?)", MAX_CALL_DEPTH);
    char *path, *data;
    size_t len;
    int seen;
    Inside *in = st->read == read_inside ? st->ud : NULL;
    if (in) in->mode = READ_GZIP;  /* a gzipped OBJ is inflated as it is parsed */
    int rc = read_named(p, st->dir, tok[1], "called file", st->read, st->ud, 0,
                        &path, &data, &len, &seen);
    if (in) in->mode = READ_TEXT;
    if (rc) return rc;
    st->depth++;
    rc = parse_named(p, path, data, len, obj_line, st);
    st->depth--;
    QR_FREE(data);
    QR_FREE(path);
    return rc;
}

static int obj_line(Parser *p, char *line, void *ud)
{
    ObjState *st = ud;
    qr_Scene *s = p->scene;
    while (blank(*line)) line++;
    /* Faces can be long (10^5 corners): parse them without a token cap. */
    if (line[0] == 'f' && blank(line[1]))
        return obj_face(p, line + 2, st);
    char *tok[MAX_TOKENS_PER_LINE];
    int n = tokenize(line, tok, MAX_TOKENS_PER_LINE);
    if (n == 0) return QR_OK;
    if (n > MAX_TOKENS_PER_LINE)
        return fail(p, QR_EINPUT, "too many values for '%.40s'", tok[0]);
    const char *kw = tok[0];
    if (!strcmp(kw, "v")) {
        if (n != 4 && n != 5)
            return fail(p, QR_EINPUT, "'v' takes 3 coordinates, found %d",
                        n - 1);
        if (s->nvertices >= QR_MAX_VERTICES)
            return fail(p, QR_EINPUT, "more than %d vertices", QR_MAX_VERTICES);
        if (grow((void **)&s->vertices, &p->vcap, s->nvertices,
                 sizeof *s->vertices))
            return nomem(p);
        for (int k = 0; k < 3; k++) {
            double *x = &s->vertices[s->nvertices][k];
            char msg[200];
            int rc = parse_number(p, tok[1 + k], x);
            if (rc) return rc;
            if (qrS_check_coord(*x, msg, sizeof msg))
                return fail(p, QR_EINPUT, "%s", msg);
        }
        s->nvertices++;
    } else if (!strcmp(kw, "f")) {
        return fail(p, QR_EINPUT, "face with 0 vertices (3 or more needed)");
    } else if (!strcmp(kw, "usemtl")) {
        if (n != 2) return fail(p, QR_EINPUT, "usemtl takes one name");
        p->material = find_material(p, tok[1]);
        if (p->material < 0)
            return fail(p, QR_EINPUT, "unknown material '%.100s'", tok[1]);
    } else if (!strcmp(kw, "mtllib")) {
        if (n < 2) return fail(p, QR_EINPUT, "mtllib names no file");
        for (int k = 1; k < n; k++) {
            int rc = load_mtl(p, st->dir, tok[k], st->read, st->ud);
            if (rc) return rc;
        }
    } else if (!strcmp(kw, "vt")) {
        return obj_texcoord(p, tok, n);
    } else if (!strcmp(kw, "call")) {
        return obj_call(p, st, tok, n);
    } else if (!strcmp(kw, "vn") || !strcmp(kw, "o") ||
               !strcmp(kw, "g") || !strcmp(kw, "s") || !strcmp(kw, "l") ||
               !strcmp(kw, "p")) {
        /* accepted; nothing the walk needs */
    } else {
        warn_unknown(p, kw);
    }
    return QR_OK;
}

/* ---- Public ---------------------------------------------------------------- */

static int scene_parse(qr_Scene **out, const char *name, const Text *text, qr_ReadFn read,
                       void *ud, qr_Error *err);

int qr_scene_parse(qr_Scene **out, const char *name, const char *obj,
                   size_t len, qr_ReadFn read, void *ud, qr_Error *err)
{
    Text t = {obj, len, 0};
    return scene_parse(out, name, &t, read, ud, err);
}

static int scene_parse(qr_Scene **out, const char *name, const Text *text, qr_ReadFn read,
                       void *ud, qr_Error *err)
{
    *out = NULL;
    qr_Scene *s = qrU_calloc(1, sizeof *s);
    Parser p = {0};
    p.file = name;
    p.err = err;
    p.scene = s;
    p.material = p.default_material = -1;
    if (!s) return qrU_error(err, QR_ENOMEM, "%s: out of memory", name);
    snprintf(s->name, sizeof s->name, "%s", name);

    /* mtllib names are relative to the OBJ's folder: name up to its last
       '/', that included. */
    const char *slash = strrchr(name, '/');
    char *dir = join("", name);
    if (dir) dir[slash ? (size_t)(slash - name) + 1 : 0] = 0;
    if (!dir || note_file(&p, name) < 0) {
        QR_FREE(dir);
        qr_scene_free(s);
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", name);
    }

    /* Numbers are read in the "C" locale, whatever the host's. */
    ObjState st = {dir, read, ud, NULL, NULL, 0, 0, 0};
    qrU_Locale loc;
    qrU_locale_begin(&loc);
    Lines ln;
    if (lines_begin(&ln, &p, obj_line, &st) == QR_OK) feed_text(&ln, text);
    int rc = lines_end(&ln);
    qrU_locale_end(&loc);
    QR_FREE(st.face);
    QR_FREE(st.uv);
    QR_FREE(dir);
    QR_FREE(p.mhash);
    for (size_t k = 0; k < p.nunusable; k++) QR_FREE(p.unusable[k]);
    QR_FREE(p.unusable);
    if (rc) {
        qr_scene_free(s);
        return rc;
    }
    int32_t ex[2];
    long twins = qrS_survey(s, &s->ndegenerate, ex);
    p.line = 0;  /* the counts are about the whole file */
    if (s->ndegenerate)
        warn(&p, "%zu triangles of zero area: kept in the table, never hit",
             s->ndegenerate);
    size_t bare = 0;
    for (size_t t = 0; t < s->ntriangles; t++) {
        const qr_Material *m = &s->materials[s->triangles[t].material];
        bare += (m->kd_map.texture || m->ke_map.texture) &&
                (!s->tri_uv || s->tri_uv[t][0] < 0);
    }
    if (bare)
        warn(&p, "%zu triangles of textured materials have no texture "
             "coordinates (vt): they use the plain Kd and Ke", bare);
    for (size_t k = 0; k < s->nmaterials; k++) {
        double lobe, scale;
        const qr_Material *m = &s->materials[k];
        if (qrS_specular(m, &lobe, &scale) && scale < 1)
            warn(&p, "material '%.60s': Kd + Ks %s= %.4g is above 1: the "
                 "walk with specular reflection scales both by %.4g", m->name,
                 lobe > 1 ? "(with the glossy lobe's (Ns + 2) / (Ns + 1)) " : "",
                 1 / scale, scale);
    }
    if (twins < 0) p.oom = 1;
    if (twins > 0)
        warn(&p, "%ld triangles coincide exactly with an earlier one (the "
             "first: triangles %d and %d, 0-based): a ray leaving one ignores "
             "the other", twins, (int)ex[0], (int)ex[1]);
    if (p.oom) {
        qr_scene_free(s);
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", name);
    }
    *out = s;
    return QR_OK;
}

/* qr_scene_load's reader: only regular files, only inside the scene's
   folder after every link is followed (root, resolved), lines bounded. */
/* A name as Windows exporters write it, found on this file system:
   backslashes taken as slashes, then each part of the path that does not
   exist matched in its folder without regard to case (the least such name
   in byte order, if several). The path from QR_MALLOC, or NULL if there
   is none (or it is the name itself). The caller's realpath check keeps
   it inside the scene's folder. */
static char *windows_name(const char *path)
{
    size_t n = strlen(path);
    char *want = QR_MALLOC(n + 1), *got = QR_MALLOC(2 * n + 2);
    struct stat st;
    if (!want || !got) goto none;
    for (size_t k = 0; k <= n; k++) want[k] = path[k] == '\\' ? '/' : path[k];
    size_t at = 0;  /* got[0 .. at-1]: the folders found so far */
    got[0] = 0;
    for (char *part = want; *part;) {
        size_t len = strcspn(part, "/");
        if (len == 0) {  /* a leading or doubled slash */
            got[at++] = '/';
            got[at] = 0;
            part++;
            continue;
        }
        memcpy(got + at, part, len);
        got[at + len] = 0;
        if (lstat(got, &st) != 0) {
            /* Not there as written: the folder's entries, case aside. */
            got[at] = 0;
            DIR *d = opendir(at ? got : ".");
            const char *best = NULL;
            char found[256];
            if (!d) goto none;
            for (struct dirent *e; (e = readdir(d));)
                if (strlen(e->d_name) == len && !strncasecmp(e->d_name, part, len) &&
                    (!best || strcmp(e->d_name, found) < 0)) {
                    snprintf(found, sizeof found, "%s", e->d_name);
                    best = found;
                }
            closedir(d);
            if (!best) goto none;
            memcpy(got + at, best, len);
            got[at + len] = 0;
        }
        at += len;
        part += len;
        if (*part == '/') {
            got[at++] = '/';
            got[at] = 0;
            part++;
        }
    }
    QR_FREE(want);
    if (!strcmp(got, path)) {
        QR_FREE(got);
        return NULL;
    }
    return got;
none:
    QR_FREE(want);
    QR_FREE(got);
    return NULL;
}

static int read_inside(void *ud, const char *path, char **data, size_t *len)
{
    Inside *in = ud;
    const char *root = in->root;
    char *real = realpath(path, NULL);
    if (!real && errno == ENOENT && (in->used = windows_name(path))) {
        path = in->used;
        real = realpath(path, NULL);
    }
    if (!real) {
        QR_FREE(in->used);
        in->used = NULL;
        return errno ? errno : ENOENT;
    }
    size_t n = strlen(root);
    int inside = !strncmp(real, root, n) && (real[n] == '/' || !strcmp(root, "/"));
    free(real);  /* realpath's own malloc */
    int gz;
    int e = !inside ? QR_READ_OUTSIDE
          : in->mode == READ_IMAGE ? qrU_read(path, 1, 0, NULL, data, len)
          : in->mode == READ_GZIP ? qrZ_read(path, 1, QR_MAX_LINE, NULL, data, len, &gz, NULL)
          : qrZ_read_text(path, 1, QR_MAX_LINE, NULL, data, len, NULL);
    if (e) {
        QR_FREE(in->used);
        in->used = NULL;
    }
    return e;
}

/* After a read through read_inside: the warning that names the file used
   where the one named was not found as written, and that file among the
   scene's. QR_OK, or the failure (out of memory), reported. */
static int warn_used(Parser *p, qr_ReadFn read, void *ud, const char *what,
                     const char *name)
{
    Inside *in = read == read_inside ? ud : NULL;
    if (!in || !in->used) return QR_OK;
    warn(p, "%s '%.200s' not found as written; '%.300s' is used", what, name, in->used);
    int noted = note_file(p, in->used);
    QR_FREE(in->used);
    in->used = NULL;
    return noted < 0 ? nomem(p) : QR_OK;
}

int qr_scene_load(qr_Scene **out, const char *path, qr_Error *err)
{
    char *data;
    size_t len;
    *out = NULL;
    const char *why = "";
    int gz = 0, e = qrZ_read(path, 0, QR_MAX_LINE, NULL, &data, &len, &gz, &why);
    if (e == ENOMEM) return qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    if (e == QR_READ_LONGLINE)
        return qrU_error(err, QR_EINPUT, "%s: a line longer than %d bytes (the "
                         "limit): not an OBJ file?", path, QR_MAX_LINE);
    if (e == QR_READ_GZIP && strstr(why, "expands"))
        return qrU_error(err, QR_EINPUT, "%s: not readable gzip data: %s "
                         "(%zu bytes)", path, why, (size_t)QR_MAX_UNZIPPED);
    if (e == QR_READ_GZIP)
        return qrU_error(err, QR_EINPUT, "%s: not readable gzip data: %s",
                         path, why);
    if (e) return qrU_error(err, QR_EIO, "%s: cannot read: %s", path, strerror(e));
    /* The folder the scene may read from, every link resolved. */
    const char *slash = strrchr(path, '/');
    char *dir = join("", slash ? path : ".");
    if (dir && slash) dir[slash == path ? 1 : (size_t)(slash - path)] = 0;
    char *root = dir ? realpath(dir, NULL) : NULL;
    QR_FREE(dir);
    if (!root) {
        QR_FREE(data);
        return qrU_error(err, errno == ENOMEM ? QR_ENOMEM : QR_EIO, "%s: cannot "
                         "resolve its folder: %s", path, strerror(errno));
    }
    Inside in = {root, READ_TEXT, NULL};
    Text text = {data, len, gz};  /* gzip: inflated as it is parsed */
    int rc = scene_parse(out, path, &text, read_inside, &in, err);
    free(root);
    QR_FREE(data);
    return rc;
}
