/* alloc.c - the failing allocator behind tests/alloc.h: allocation number
   qr_alloc_fail_at (counting from 0 after each reset of qr_alloc_count)
   returns NULL; -1 never fails. */
#include <stdlib.h>

#include "alloc.h"

long qr_alloc_fail_at = -1, qr_alloc_count;

static int fail(void)
{
    return qr_alloc_fail_at >= 0 && qr_alloc_count++ == qr_alloc_fail_at;
}

void *qr_test_malloc(size_t n)
{
    return fail() ? NULL : malloc(n);
}

void *qr_test_realloc(void *p, size_t n)
{
    return fail() ? NULL : realloc(p, n);
}

void *qr_test_calloc(size_t n, size_t size)
{
    return fail() ? NULL : calloc(n, size);
}
