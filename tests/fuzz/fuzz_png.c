/* fuzz_png.c - libFuzzer harness for the texture readers: the input is
   taken as a texture file (PNG by png.c, PNM and PFM by ppm.c, dispatched
   by texture.c), and if it decodes, every texel of every pyramid level is
   read and the lookups are made at a few coordinates. Whatever it is,
   qrT_decode must give a whole texture or refuse with a reason, and never
   read or write out of bounds. Built by `make fuzz`; tests/corpus/png is
   its seed corpus (tools/mkpng.py's fixtures). */
#include <stdlib.h>

#include "qr_internal.h"

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    qr_Texture t;
    const char *why = NULL;
    if (qrT_decode(&t, data, size, &why) != QR_OK) {
        if (!why || t.level[0]) abort();
        return 0;
    }
    volatile float sum = 0;
    for (int l = 0; l < t.levels; l++)
        for (size_t i = 0; i < 3 * (size_t)t.lw[l] * (size_t)t.lh[l]; i++) sum += t.level[l][i];
    qr_TexMap m = {1, {0.25, -3, 0}, {2, 1, 1}, 0};
    double out[3], lo[3], hi[3];
    for (int clamp = 0; clamp < 2; clamp++) {
        m.clamp = clamp;
        qrT_sample(&t, &m, -0.3, 1.7, out);
        qrT_sample_lod(&t, &m, 0.99, 0.01, 37.5, out);
        const double uv[3][2] = {{0, 0}, {1.5, 0.2}, {0.3, 2}};
        qrT_mean(&t, &m, uv, out);
    }
    qrT_range(&t, lo, hi);
    qrT_free(&t);
    return 0;
}
