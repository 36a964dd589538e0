/* fuzz_partial.c - libFuzzer harness for partials and states: the input,
   its last line replaced by its own checksum (so that mutations get past
   the checksum to the parser), is read by qr_partial_parse; if it reads,
   it is continued on the closed furnace (scenes/furnace.obj, run from the
   repository's root) as --resume would, to its own N and to 64 paths
   more. A partial must be read whole or refused with a message; a state
   that reads must continue or be refused, never read or write out of
   bounds, and never make a deposit outside the sums. Built by `make
   fuzz`; tests/corpus/partial is its seed corpus (states of the furnace
   from `qmcrad -n 300 --save-state`, both walks, and a stopped one). */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qr_internal.h"

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    static qr_Scene *scene;
    qr_Error err;
    if (!scene && qr_scene_load(&scene, "scenes/furnace.obj", &err) != QR_OK) abort();
    /* The input without its trailer (if it has one), and a true one. */
    size_t body = size >= 29 && !memcmp(data + size - 29, "# checksum: ", 12) ? size - 29 : size;
    char *buf = malloc(body + 30);
    if (!buf) return 0;
    memcpy(buf, data, body);
    qrU_Check c;
    qrU_check_init(&c);
    qrU_check_add(&c, buf, body);
    snprintf(buf + body, 30, "# checksum: %016" PRIx64 "\n", qrU_check_end(&c));
    qr_Solution *st = NULL;
    int rc = qr_partial_parse(&st, "fuzz", buf, body + 29, &err);
    free(buf);
    if (rc != QR_OK) {
        if (st || !err.message[0]) abort();
        return 0;
    }
    for (int more = 0; more < 2; more++) {
        qr_Options opt = qr_options_default();
        opt.walk = st->walk;
        opt.sequence = st->sequence;
        opt.seed = st->seed;
        opt.threads = 1;
        opt.keep_stops = 1;
        opt.paths = st->paths + (more ? 64 : 0);
        if (opt.paths > QR_MAX_PATHS || opt.paths > 100000) break;  /* time */
        qr_Solution *out = NULL;
        rc = qr_resume(&out, scene, &opt, st, &err);
        if ((rc == QR_OK) != (out != NULL)) abort();
        qr_solution_free(out);
    }
    qr_solution_free(st);
    return 0;
}
