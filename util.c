/* util.c - the bottom layer, used by every other file and using none:
   the error helper, a triangle's normal, the clock, memory, the "C"
   locale, whole-file reading and atomic output.

   Nothing here knows about the walk; bvh.c and util.c alone make a ray
   caster (tests/caster.c links just those two).

   Atomic output. A regular file is written to a temporary file beside it
   and renamed into place when complete, so a reader never sees half a
   file. The temporary file is created exclusively (O_CREAT | O_EXCL |
   O_NOFOLLOW) under a name of 64 random bits, so nothing planted there is
   followed or truncated, and with the replaced file's permission bits. "-"
   is standard output; a symlink, a device or a pipe is written through,
   in place, and never replaced: /dev/stdout stays a link, whatever it
   points to, and a link to a regular file stays a link to it. */
/* clock_gettime, uselocale, newlocale: POSIX, not C11; madvise's
   MADV_HUGEPAGE: the BSD and Linux extensions of _DEFAULT_SOURCE. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#ifndef _DEFAULT_SOURCE
#define _DEFAULT_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <locale.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "qr_internal.h"

int qrU_error(qr_Error *err, int code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
        /* One clean line whatever a path or a file held: every byte that
           is not printable ASCII (newlines, escapes, UTF-8) becomes '?'. */
        for (char *c = err->message; *c; c++)
            if ((unsigned char)*c < 0x20 || (unsigned char)*c > 0x7e) *c = '?';
        err->code = code;
    }
    return code;
}

double qrU_unit_normal(const double a[3], const double b[3], const double c[3],
                       double n[3])
{
    /* The edges scaled by 2^-s, s the exponent of their largest component,
       so that the squares below neither underflow (a triangle 1e-100
       across) nor overflow; a power of two scales exactly, so the normal
       and the length are the same bits as unscaled wherever those do not
       underflow. */
    double e1[3], e2[3], m = 0;
    int s = 0;
    for (int k = 0; k < 3; k++) {
        e1[k] = b[k] - a[k];
        e2[k] = c[k] - a[k];
        m = fmax(m, fmax(fabs(e1[k]), fabs(e2[k])));
    }
    /* Within 2^-250 .. 2^250 the fourth powers below are normal: no
       scaling, and no libm call, for every ordinary triangle. */
    if (m > 0 && isfinite(m) && !(m >= 0x1p-250 && m <= 0x1p250)) {
        frexp(m, &s);
        double f = ldexp(1, -s);  /* exact */
        for (int k = 0; k < 3; k++) {
            e1[k] *= f;
            e2[k] *= f;
        }
    }
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (int k = 0; k < 3; k++) n[k] = len > 0 ? n[k] / len : 0;
    return s ? ldexp(len, 2 * s) : len;
}

double qrU_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

uint64_t qrU_hash(const void *data, size_t n)
{
    const unsigned char *p = data;
    uint64_t h = 14695981039346656037ull;  /* FNV-1a */
    for (size_t k = 0; k < n; k++) h = (h ^ p[k]) * 1099511628211ull;
    return h ^ (h >> 29);  /* the high bits into the low ones a table uses */
}

void qrU_check_init(qrU_Check *c)
{
    memset(c, 0, sizeof *c);
    c->h = 0x9e3779b97f4a7c15ull;
}

static void check_word(qrU_Check *c, const unsigned char *p)
{
    uint64_t x = 0;
    for (int b = 0; b < 8; b++) x |= (uint64_t)p[b] << (8 * b);
    c->h = (c->h ^ x) * 0xff51afd7ed558ccdull;
    c->h ^= c->h >> 32;
}

void qrU_check_add(qrU_Check *c, const void *data, size_t n)
{
    const unsigned char *p = data;
    size_t k = 0;
    for (; k < n && c->n % 8; k++) {  /* the word begun before */
        c->tail[c->n++ % 8] = p[k];
        if (c->n % 8 == 0) check_word(c, c->tail);
    }
    for (; k + 8 <= n; k += 8, c->n += 8) check_word(c, p + k);  /* whole words */
    for (; k < n; k++) c->tail[c->n++ % 8] = p[k];
}

uint64_t qrU_check_end(qrU_Check *c)
{
    unsigned char last[8] = {0};
    memcpy(last, c->tail, c->n % 8);
    check_word(c, last);
    return (c->h ^ c->n) * 0xc4ceb9fe1a85ec53ull;
}

/* ---- 128-bit sums ---------------------------------------------------------- */

double qrU_sum_double(qr_Sum s)
{
    if (s.hi == 0) return (double)s.lo;  /* correctly rounded (C11 F.4) */
    /* Shift the top bit to bit 127: its top 64 bits m, the bits below
       folded into m's lowest bit, which lies below the rounding bit of
       a 53-bit mantissa, so (double)m rounds as the whole value would. */
    int z = 0;
    while (!(s.hi >> 63)) {
        s.hi = s.hi << 1 | s.lo >> 63;
        s.lo <<= 1;
        z++;
    }
    return ldexp((double)(s.hi | (s.lo != 0)), 64 - z);
}

/* s / 10^19 into *s; returns the remainder. */
static uint64_t sum_divide(qr_Sum *s)
{
    const uint64_t d = 10000000000000000000ull;
    uint64_t q_hi = s->hi / d, r = s->hi % d, q_lo = 0;
    for (int b = 63; b >= 0; b--) {  /* long division of (r, lo) by d */
        int over = r >> 63;
        r = r << 1 | (s->lo >> b & 1);
        if (over || r >= d) {
            r -= d;
            q_lo |= 1ull << b;
        }
    }
    *s = (qr_Sum){q_lo, q_hi};
    return r;
}

char *qrU_sum_format(qr_Sum s, char buf[40])
{
    uint64_t part[3];
    int n = 0;
    do part[n++] = sum_divide(&s);
    while ((s.hi || s.lo) && n < 3);
    int at = snprintf(buf, 40, "%" PRIu64, part[n - 1]);
    for (int k = n - 2; k >= 0; k--) at += snprintf(buf + at, (size_t)(40 - at), "%019" PRIu64, part[k]);
    return buf;
}

const char *qrU_sum_scan(const char *p, qr_Sum *s)
{
    qr_Sum v = {0, 0};
    int n = 0;
    for (; *p >= '0' && *p <= '9'; p++, n++) {
        /* v = 10 v + digit, the low half's product in 32-bit halves */
        uint64_t a = (v.lo & 0xffffffffu) * 10, b = (v.lo >> 32) * 10;
        uint64_t lo = a + (b << 32), carry = (b >> 32) + (lo < a);
        if (v.hi > (UINT64_MAX - carry) / 10) return NULL;
        v.hi = v.hi * 10 + carry;
        v.lo = lo + (uint64_t)(*p - '0');
        if (v.lo < lo && ++v.hi == 0) return NULL;
    }
    if (n == 0) return NULL;
    *s = v;
    return p;
}

/* ---- Memory ------------------------------------------------------------- */

/* Marks the huge pages wholly inside [p, p + n) for the kernel, if n is
   large and the system knows MADV_HUGEPAGE; only a hint, never an error. */
static void *huge_pages(void *p, size_t n)
{
#ifdef MADV_HUGEPAGE
    const uintptr_t huge = (uintptr_t)2 << 20;
    if (p && n >= ((size_t)4 << 20)) {
        uintptr_t a = ((uintptr_t)p + huge - 1) & ~(huge - 1);
        uintptr_t b = ((uintptr_t)p + n) & ~(huge - 1);
        if (b > a) (void)madvise((void *)a, b - a, MADV_HUGEPAGE);
    }
#else
    (void)n;
#endif
    return p;
}

void *qrU_malloc(size_t n)
{
    return huge_pages(malloc(n), n);
}

void *qrU_realloc(void *p, size_t n)
{
    return huge_pages(realloc(p, n), n);
}

void *qrU_sys_calloc(size_t n, size_t size)
{
    return huge_pages(calloc(n, size), n * size);  /* calloc checked n * size */
}

void *qrU_calloc(size_t n, size_t size)
{
    if (size && n > SIZE_MAX / size) return NULL;
    size_t bytes = n * size;
#ifdef QR_CALLOC
    return QR_CALLOC(bytes > 0 ? bytes : 1, 1);
#else
    void *p = QR_MALLOC(bytes > 0 ? bytes : 1);
    if (p) memset(p, 0, bytes);
    return p;
#endif
}

/* ---- Parallel loops ------------------------------------------------------------ */

typedef struct Part {
    void (*fn)(void *ud, size_t a, size_t b);
    void *ud;
    size_t a, b;
} Part;

static void *run_part(void *arg)
{
    Part *p = arg;
    p->fn(p->ud, p->a, p->b);
    return NULL;
}

int qrU_cpus(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > 64 ? 64 : (int)n;
}

#define PARALLEL_MIN 16384  /* iterations below which a loop stays on one thread */

enum { MAX_PARTS = 64 };

static int parts_of(int nthreads)
{
    return nthreads < 1 ? 1 : nthreads > MAX_PARTS ? MAX_PARTS : nthreads;
}

/* fn over [0, n) in parts consecutive parts, each on a thread of its own. */
static void run_parts(int parts, size_t n, void (*fn)(void *ud, size_t a, size_t b), void *ud)
{
    Part part[MAX_PARTS];
    pthread_t tid[MAX_PARTS];
    int started[MAX_PARTS] = {0};
    int k;
    size_t q = n / (size_t)parts, r = n % (size_t)parts;  /* r k < 64^2 */
    for (k = 0; k < parts; k++)
        part[k] = (Part){fn, ud, q * (size_t)k + r * (size_t)k / (size_t)parts, 0};
    for (k = 0; k < parts; k++) part[k].b = k + 1 < parts ? part[k + 1].a : n;
    for (k = 1; k < parts; k++)
        started[k] = pthread_create(&tid[k], NULL, run_part, &part[k]) == 0;
    run_part(&part[0]);
    for (k = 1; k < parts; k++)
        if (started[k]) pthread_join(tid[k], NULL);
        else run_part(&part[k]);
}

void qrU_parallel(int nthreads, size_t n, void (*fn)(void *ud, size_t a, size_t b),
                  void *ud)
{
    /* Below PARALLEL_MIN a thread costs more than it saves. */
    run_parts(n < PARALLEL_MIN ? 1 : parts_of(nthreads), n, fn, ud);
}

/* qrU_parallel_each's parts: part k does items k, k + parts, ... */
typedef struct Each {
    void (*fn)(void *ud, size_t i);
    void *ud;
    size_t n, parts;
} Each;

static void each_part(void *ud, size_t a, size_t b)
{
    const Each *e = ud;
    for (size_t k = a; k < b; k++)
        for (size_t i = k; i < e->n; i += e->parts) e->fn(e->ud, i);
}

void qrU_parallel_each(int nthreads, size_t n, void (*fn)(void *ud, size_t i), void *ud)
{
    int parts = n < 2 ? 1 : parts_of(nthreads);
    if ((size_t)parts > n) parts = (int)n;
    Each e = {fn, ud, n, (size_t)parts};
    run_parts(parts, (size_t)parts, each_part, &e);
}

/* The block from QR_MALLOC, rounded up to the alignment; the byte before
   the aligned start holds how far it was moved (1 .. align), which is all
   qrU_aligned_free needs to find the block again. */
void *qrU_aligned_alloc(size_t align, size_t n)
{
    QR_ASSERT(align >= 1 && align <= 256 && (align & (align - 1)) == 0);
    if (n > SIZE_MAX - align) return NULL;
    unsigned char *raw = QR_MALLOC(n + align);
    if (!raw) return NULL;
    size_t shift = align - (size_t)((uintptr_t)raw % align);  /* 1 .. align */
    raw[shift - 1] = (unsigned char)(shift - 1);
    return raw + shift;
}

void qrU_aligned_free(void *p)
{
    if (!p) return;
    unsigned char *a = p;
    QR_FREE(a - 1 - a[-1]);
}

/* ---- The "C" locale ------------------------------------------------------ */

void qrU_locale_begin(qrU_Locale *l)
{
    /* newlocale of "C" for every category needs no allocation in glibc
       (it is the built-in object); if it fails all the same, the numbers
       stay in the host's locale, as they would without this. */
    locale_t c = newlocale(LC_ALL_MASK, "C", (locale_t)0);
    l->c = c;
    l->old = c ? uselocale(c) : NULL;
}

void qrU_locale_end(qrU_Locale *l)
{
    if (!l->c) return;
    uselocale((locale_t)l->old);
    freelocale((locale_t)l->c);
    l->c = l->old = NULL;
}

/* ---- Files --------------------------------------------------------------- */

/* Grows buf to hold at least need bytes; 0 or ENOMEM. */
static int reserve(char **buf, size_t *cap, size_t need)
{
    if (need <= *cap) return 0;
    size_t c = *cap * 2 > need ? *cap * 2 : need;
    char *b = c > *cap ? QR_REALLOC(*buf, c) : NULL;
    if (!b) return ENOMEM;
    *buf = b;
    *cap = c;
    return 0;
}

int qrU_read(const char *path, int regular_only, size_t max_line, const char *magic,
             char **data, size_t *len)
{
    /* O_NONBLOCK: opening a FIFO without a writer must not wait; it is
       refused below, or read as an ordinary stream, blocking (a FIFO whose
       writer has not come reads as empty: read gives 0 without one). */
    int fd = open(path, O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    struct stat st;
    if (fd < 0) return errno ? errno : ENOENT;
    if (fstat(fd, &st) != 0 || S_ISDIR(st.st_mode) ||
        (regular_only && !S_ISREG(st.st_mode))) {
        int e = S_ISDIR(st.st_mode) ? EISDIR : QR_READ_NOTREG;
        close(fd);
        return e;
    }
    int flags = fcntl(fd, F_GETFL);
    if (!S_ISREG(st.st_mode) && flags >= 0) fcntl(fd, F_SETFL, flags & ~O_NONBLOCK);
    size_t nmagic = magic ? strlen(magic) : 0;
    if (!data) {  /* only asked whether it exists */
        close(fd);
        return 0;
    }
    /* A regular file's buffer at its size at once (up to 256 MiB, so that a
       huge sparse file is still refused by its first lines), with room to
       see the end: no copies as it grows. */
    size_t cap = 1 << 16, n = 0, line = 0;  /* bytes of the line being read */
    if (S_ISREG(st.st_mode) && st.st_size > 0)
        cap += st.st_size < (1 << 28) ? (size_t)st.st_size : (size_t)1 << 28;
    char *buf = QR_MALLOC(cap);
    int e = buf ? 0 : ENOMEM, gz = 0;  /* gzip data: its lines are inside */
    while (!e) {
        if ((e = reserve(&buf, &cap, n + (1 << 16)))) break;
        /* At most 1 MiB a read, so that a line too long is seen early. */
        ssize_t got = read(fd, buf + n, cap - n < (1 << 20) ? cap - n : (1 << 20));
        if (got < 0 && errno == EINTR) continue;
        if (got < 0) e = errno ? errno : EIO;
        if (got <= 0) break;
        /* The line now being read: what follows the chunk's last line end
           (found from the chunk's end, so usually in a few bytes). */
        size_t i = n + (size_t)got;
        while (i > n && buf[i - 1] != '\n' && buf[i - 1] != '\r') i--;
        line = i > n ? n + (size_t)got - i : line + (size_t)got;
        n += (size_t)got;
        gz = n >= 2 && (unsigned char)buf[0] == 0x1f && (unsigned char)buf[1] == 0x8b;
        if (max_line && line > max_line && !gz) e = QR_READ_LONGLINE;
        /* Not what it must begin with: stop now (a device of endless bytes
           is refused after its first few). */
        if (nmagic && !gz && memcmp(buf, magic, n < nmagic ? n : nmagic))
            e = QR_READ_NOTMAGIC;
    }
    close(fd);
    if (e) {
        QR_FREE(buf);
        return e;
    }
    *data = buf;
    *len = n;
    return 0;
}

const char *qrU_read_error(int e)
{
    return e == QR_READ_NOTREG ? "not a regular file"
         : e == QR_READ_OUTSIDE ? "outside the scene's folder"
         : e == QR_READ_LONGLINE ? "a line longer than the limit"
         : e == QR_READ_GZIP ? "gzip data that is corrupt, cut short or too large"
         : e == QR_READ_NOTMAGIC ? "not the kind of file asked for (its first bytes)"
         : strerror(e);
}

int qr_read_file(void *ud, const char *path, char **data, size_t *len)
{
    (void)ud;
    return qrU_read(path, 0, QR_MAX_LINE, NULL, data, len);
}

/* A string copy from QR_MALLOC, or NULL. */
static char *dup_string(const char *s, size_t extra)
{
    size_t n = strlen(s);
    char *d = QR_MALLOC(n + extra + 1);
    if (d) memcpy(d, s, n + 1);
    return d;
}

/* 64 bits nobody can guess from outside: /dev/urandom, or where it cannot
   be read the clock, the process and a counter through splitmix64. */
static uint64_t unpredictable(void)
{
    static _Atomic unsigned long counter;  /* only makes names differ */
    uint64_t x = 0;
    int fd = open("/dev/urandom", O_RDONLY | O_CLOEXEC);
    if (fd >= 0) {
        ssize_t n = read(fd, &x, sizeof x);
        close(fd);
        if (n == (ssize_t)sizeof x) return x;
    }
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    x = (uint64_t)ts.tv_nsec ^ ((uint64_t)ts.tv_sec << 30) ^
        ((uint64_t)getpid() << 48) ^ (uint64_t)++counter;
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

/* Creates path.tmp.<16 hex digits> exclusively, never through a link, with
   the mode of the file it will replace (or 0666 less the umask). */
static int open_temporary(qrU_Out *o, const struct stat *old)
{
    size_t n = strlen(o->path);
    if (!(o->tmp = dup_string(o->path, 21))) return ENOMEM;
    for (int tries = 0; tries < 100; tries++) {
        snprintf(o->tmp + n, 22, ".tmp.%016llx",
                 (unsigned long long)unpredictable());
        int fd = open(o->tmp, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW |
                      O_CLOEXEC, 0666);
        if (fd < 0 && errno == EEXIST) continue;
        if (fd < 0) break;
        if (old && fchmod(fd, old->st_mode & 07777) != 0) {
            int e = errno;
            close(fd);
            unlink(o->tmp);
            return e;
        }
        if (!(o->f = fdopen(fd, "wb"))) {
            int e = errno;
            close(fd);
            unlink(o->tmp);
            return e;
        }
        return 0;
    }
    int e = errno ? errno : EEXIST;
    QR_FREE(o->tmp);
    o->tmp = NULL;
    return e;
}

int qrU_out_open(qrU_Out *o, const char *path, qr_Error *err)
{
    struct stat st;
    int e = 0;
    memset(o, 0, sizeof *o);
    if (!(o->path = dup_string(path, 0)))
        return qrU_error(err, QR_ENOMEM, "%s: out of memory", path);
    int exists = strcmp(path, "-") != 0 && lstat(path, &st) == 0;
    if (!strcmp(path, "-")) {
        o->f = stdout;
    } else if (exists && (S_ISLNK(st.st_mode) || !S_ISREG(st.st_mode))) {
        /* A link, a device, a pipe: written through, in place, never
           replaced (docs/FORMATS.md, "Pictures"); a link to nothing fails here,
           ENOENT, as there is no O_CREAT. */
        int fd = open(path, O_WRONLY | O_TRUNC | O_CLOEXEC);
        o->f = fd < 0 ? NULL : fdopen(fd, "wb");
        e = errno;
        if (fd >= 0 && !o->f) close(fd);
    } else {
        e = open_temporary(o, exists ? &st : NULL);
    }
    if (!o->f) {
        qrU_error(err, e == ENOMEM ? QR_ENOMEM : QR_EIO, "%s: cannot write: %s",
                  path, strerror(e ? e : EIO));
        QR_FREE(o->path);
        o->path = NULL;
        return err ? err->code : QR_EIO;
    }
    qrU_locale_begin(&o->locale);
    return QR_OK;
}

void qrU_out_abort(qrU_Out *o)
{
    qrU_locale_end(&o->locale);
    if (o->f != stdout) fclose(o->f);
    o->f = NULL;
    if (o->tmp) unlink(o->tmp);
    QR_FREE(o->path);
    QR_FREE(o->tmp);
    o->path = o->tmp = NULL;
}

int qrU_out_close(qrU_Out *o, qr_Error *err)
{
    qrU_locale_end(&o->locale);
    int bad = fflush(o->f) != 0 || ferror(o->f);
    int e = errno;
    if (o->f != stdout && fclose(o->f) != 0 && !bad) {
        bad = 1;
        e = errno;
    }
    o->f = NULL;
    if (!bad && o->tmp && rename(o->tmp, o->path) != 0) {
        bad = 1;
        e = errno;
    }
    if (bad && o->tmp) unlink(o->tmp);
    int rc = bad ? qrU_error(err, QR_EIO, "%s: write failed: %s", o->path,
                             strerror(e ? e : EIO))
                 : QR_OK;
    QR_FREE(o->path);
    QR_FREE(o->tmp);
    o->path = o->tmp = NULL;
    return rc;
}
