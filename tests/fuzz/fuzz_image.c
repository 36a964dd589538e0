/* fuzz_image.c - libFuzzer harness for the PPM and PFM readers. Built by
   `make fuzz`; tests/corpus/image is its seed corpus. */
#include "qr_internal.h"

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    qr_Image *img;
    qr_Error err;
    if (qr_image_parse(&img, "fuzz", data, size, &err) == QR_OK) qr_image_free(img);
    return 0;
}
