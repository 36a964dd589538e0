/* alloc.h - the failing allocator of the tests, as the library's
   allocation hooks (qr_internal.h): built with
   -DQR_ALLOC_HEADER='"tests/alloc.h"', every allocation of the library
   goes through tests/alloc.c, which can make the n-th one fail. */
#ifndef QR_TEST_ALLOC_H
#define QR_TEST_ALLOC_H

#include <stddef.h>

extern long qr_alloc_fail_at, qr_alloc_count;
void *qr_test_malloc(size_t n);
void *qr_test_realloc(void *p, size_t n);
void *qr_test_calloc(size_t n, size_t size);

#define QR_MALLOC(n) qr_test_malloc(n)
#define QR_REALLOC(p, n) qr_test_realloc(p, n)
#define QR_FREE(p) free(p)
#define QR_CALLOC(n, size) qr_test_calloc(n, size)

#endif
