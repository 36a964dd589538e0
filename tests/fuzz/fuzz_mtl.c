/* fuzz_mtl.c - libFuzzer harness for the MTL parser: the input is the MTL
   file that a fixed one-triangle OBJ names. A scene that loads is solved
   with a few paths (solve.h). Built by `make fuzz`; tests/corpus/mtl is
   its seed corpus. */
#include <stdlib.h>
#include <string.h>

#include "solve.h"

typedef struct Input {
    const unsigned char *data;
    size_t size;
} Input;

static int read_input(void *ud, const char *path, char **data, size_t *len)
{
    const Input *in = ud;
    (void)path;
    if (!data) return 0;
    *data = malloc(in->size + 1);
    if (!*data) return 12;
    memcpy(*data, in->data, in->size);
    *len = in->size;
    return 0;
}

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    static const char obj[] = "mtllib fuzz.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
                              "v 0 0 1\nusemtl m\nf 1 2 3\nf 1 3 4\n";
    Input in = {data, size};
    qr_Scene *s;
    qr_Error err;
    if (qr_scene_parse(&s, "fuzz.obj", obj, sizeof obj - 1, read_input, &in,
                       &err) != QR_OK)
        return 0;
    solve_and_free(s);
    return 0;
}
