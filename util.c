/* util.c - the bottom layer, used by every other file and using none:
   the error helper, a triangle's normal, the clock, memory, the "C"
   locale, whole-file reading and atomic output.

   Nothing here knows about the walk; bvh.c and util.c alone make a ray
   caster (tests/caster.c links just those two).

   Atomic output. A regular file is written to a temporary file beside it
   (path.tmp.PID) and renamed into place when complete, so a reader never
   sees half a file; "-" is standard output, and a path that is not a
   regular file (a device, a pipe) is written in place, never replaced. */
/* clock_gettime, uselocale, newlocale: POSIX, not C11. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <string.h>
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
        err->code = code;
    }
    return code;
}

double qrU_unit_normal(const double a[3], const double b[3], const double c[3],
                       double n[3])
{
    double e1[3], e2[3];
    for (int k = 0; k < 3; k++) {
        e1[k] = b[k] - a[k];
        e2[k] = c[k] - a[k];
    }
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (int k = 0; k < 3; k++) n[k] = len > 0 ? n[k] / len : 0;
    return len;
}

double qrU_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- Memory ------------------------------------------------------------- */

void *qrU_calloc(size_t n, size_t size)
{
    if (size && n > SIZE_MAX / size) return NULL;
    size_t bytes = n * size;
    void *p = QR_MALLOC(bytes > 0 ? bytes : 1);
    if (p) memset(p, 0, bytes);
    return p;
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

int qr_read_file(void *ud, const char *path, char **data, size_t *len)
{
    (void)ud;
    FILE *f = fopen(path, "rb");
    if (!f) return errno ? errno : ENOENT;
    if (!data) {  /* only asked whether it exists */
        fclose(f);
        return 0;
    }
    size_t cap = 1 << 16, n = 0;
    char *buf = QR_MALLOC(cap);
    int e = 0;
    while (buf) {
        if (n == cap) {
            char *b = cap < SIZE_MAX / 2 ? QR_REALLOC(buf, cap * 2) : NULL;
            if (!b) { QR_FREE(buf); buf = NULL; break; }
            buf = b;
            cap *= 2;
        }
        size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0) {
            if (ferror(f)) e = errno ? errno : EIO;
            break;
        }
    }
    fclose(f);
    if (!buf) return ENOMEM;
    if (e) {
        QR_FREE(buf);
        return e;
    }
    *data = buf;
    *len = n;
    return 0;
}

int qrU_out_open(qrU_Out *o, const char *path, qr_Error *err)
{
    struct stat st;
    memset(o, 0, sizeof *o);
    if (strlen(path) >= sizeof o->path)
        return qrU_error(err, QR_EIO, "%s: path too long", path);
    strcpy(o->path, path);
    if (!strcmp(path, "-")) {
        o->f = stdout;
        o->direct = 1;
    } else if (stat(path, &st) == 0 && !S_ISREG(st.st_mode)) {
        /* A device or a pipe: written in place, never replaced. */
        o->direct = 1;
        o->f = fopen(path, "wb");
    } else {
        snprintf(o->tmp, sizeof o->tmp, "%s.tmp.%ld", path, (long)getpid());
        o->f = fopen(o->tmp, "wb");
    }
    if (!o->f)
        return qrU_error(err, QR_EIO, "%s: cannot write: %s", path,
                         strerror(errno));
    qrU_locale_begin(&o->locale);
    return QR_OK;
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
    if (!bad && !o->direct && rename(o->tmp, o->path) != 0) {
        bad = 1;
        e = errno;
    }
    if (bad) {
        if (!o->direct) remove(o->tmp);
        return qrU_error(err, QR_EIO, "%s: write failed: %s", o->path,
                         strerror(e ? e : EIO));
    }
    return QR_OK;
}
