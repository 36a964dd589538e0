/* fuzz_gzip.c - libFuzzer harness for inflate.c: the input is taken as
   gzip data (bound 4 MiB) and as a zlib stream (1 MiB); whatever
   it is, qrZ_gunzip and qrZ_zlib must either give bytes whose checksum they
   checked or refuse with a reason, and never read or write out of bounds.
   The gzip data is inflated as a stream too (qrZ_gunzip_to, in pieces
   after a 32 KiB window): the same answer, the same reason, and the same
   bytes handed over as inflated whole (up to the error, if any). Built by
   `make fuzz`; tests/corpus/gzip is its seed corpus (tools/mkgzip.py's
   fixtures). */
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

typedef struct Seen {
    const unsigned char *whole;  /* what qrZ_gunzip gave, or NULL */
    size_t len, at;
} Seen;

static int compare(void *ud, const unsigned char *p, size_t n)
{
    Seen *s = ud;
    if (s->whole && (s->at + n > s->len || memcmp(s->whole + s->at, p, n))) abort();
    s->at += n;
    return 0;
}

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    for (int zlib = 0; zlib < 2; zlib++) {
        unsigned char *out = NULL;
        size_t len = 0;
        const char *why = NULL;
        size_t max = zlib ? 1 << 20 : 1 << 22;  /* past one piece: the window slides */
        int rc = zlib ? qrZ_zlib(data, size, max, &out, &len, &why)
                      : qrZ_gunzip(data, size, max, &out, &len, &why);
        if (rc == QR_OK ? len > max || (len && !out) : !why || out) abort();
        if (!zlib) {
            Seen seen = {rc == QR_OK ? out : NULL, len, 0};
            const char *why2 = NULL;
            int rc2 = qrZ_gunzip_to(data, size, max, compare, &seen, &why2);
            if (rc2 != rc || (rc == QR_OK && seen.at != len) ||
                (rc != QR_OK && (!why2 || strcmp(why, why2))))
                abort();
        }
        QR_FREE(out);
    }
    return 0;
}
