/* fuzz_obj.c - libFuzzer harness for the OBJ parser: the input is an OBJ
   file; every mtllib it names reads one small fixed MTL. A scene that loads
   is also solved with a few paths (solve.h). Built by `make fuzz`; tests/corpus/obj is its seed corpus. */
#include <stdlib.h>
#include <string.h>

#include "solve.h"

static const char mtl[] = "newmtl m\nKd 0.5 0.5 0.5\nKe 1 1 1\n"
                          "newmtl w\nKd 0.8 0.8 0.8\n";

static int read_mtl(void *ud, const char *path, char **data, size_t *len)
{
    (void)ud;
    (void)path;
    if (!data) return 0;
    *len = sizeof mtl - 1;
    *data = malloc(sizeof mtl);
    if (!*data) return 12;
    memcpy(*data, mtl, sizeof mtl);
    return 0;
}

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_parse(&s, "fuzz.obj", (const char *)data, size, read_mtl, NULL,
                       &err) != QR_OK)
        return 0;
    solve_and_free(s);
    return 0;
}
