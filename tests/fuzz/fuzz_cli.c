/* fuzz_cli.c - libFuzzer harness for the command line: the input, cut at
   its NUL bytes, is an argument list for qmcrad's option parser (main.c,
   included whole, its main renamed), and the output paths it names go
   through the checks made before any work (same_file, outputs_distinct,
   outputs_writable: stat, lstat and access only, nothing written). Built
   by `make fuzz`; tests/corpus/cli is its seed corpus. */
int qmcrad_main(int argc, char **argv);
#define main qmcrad_main
#include "../../main.c"
#undef main
#include <fcntl.h>

int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size);
int LLVMFuzzerTestOneInput(const unsigned char *data, size_t size)
{
    char *buf = malloc(size + 1);
    char *argv[66];
    int argc = 1;
    if (!buf) return 0;
    memcpy(buf, data, size);
    buf[size] = 0;
    argv[0] = "qmcrad";
    for (char *p = buf; argc < 65 && p <= buf + size; p += strlen(p) + 1)
        argv[argc++] = p;
    argv[argc] = NULL;
    Cli c;
    cli_defaults(&c);
    /* The parser's messages to /dev/null for the call, libFuzzer's not. */
    fflush(stdout);
    fflush(stderr);
    int out = dup(1), errfd = dup(2), null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    if (parse_args(&c, argc, argv) == 0) {
        const char *scene = c.scene;
        if (outputs_distinct(&c, &scene, 1) == 0) (void)outputs_writable(&c);
        qr_Error err;
        (void)qr_render_check(&c.ropt, &err);
    }
    fflush(stdout);
    fflush(stderr);
    dup2(out, 1);
    dup2(errfd, 2);
    close(out);
    close(errfd);
    close(null);
    free(buf);
    return 0;
}
