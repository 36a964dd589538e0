/* fuzz_jpeg.c - libFuzzer harness for the JPEG and TGA decoders (jpeg.c,
   ppm.c's qrP_tga_parse): the input is taken as both. Whatever it is, each
   must give a whole image within the size limits, every sample of which
   is read, or refuse with a reason and nothing allocated; never read or
   write out of bounds. Built by `make fuzz`; tests/corpus/jpeg is its
   corpus (tests/jpeg's and tests/tga's fixtures and what fuzzing found
   from them, merged). */
#include <stdlib.h>

#include "qr_internal.h"

static void check(int rc, int w, int h, int ch, const unsigned char *v, const char *why)
{
    if (rc != QR_OK) {
        if (!why || v) abort();
        return;
    }
    if (w < 1 || h < 1 || w > QR_MAX_IMAGE || h > QR_MAX_IMAGE || (ch != 1 && ch != 3) || !v)
        abort();
    volatile unsigned sum = 0;
    for (size_t k = 0; k < (size_t)w * (size_t)h * (size_t)ch; k++) sum += v[k];
}

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    qrJ_Image j;
    const char *why = NULL;
    int rc = qrJ_decode(data, size, &j, &why);
    check(rc, j.width, j.height, j.channels, j.v, why);
    qrJ_free(&j);
    qrP_Tga t;
    why = NULL;
    rc = qrP_tga_parse(data, size, &t, &why);
    check(rc, t.width, t.height, t.channels, t.v, why);
    qrP_tga_free(&t);
    return 0;
}
