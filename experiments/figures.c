/* figures.c - the pictures of docs/figures (make figures), with the times
   they took, in docs/figures/figures.md:

   - figure 6 of [Kel96]: the conference room (scenes/conference-lit.obj)
     from inside, at 16384 paths (the paper's count) and at 10^6;
   - figure 5: the progressive Cornell box, the previews after 4.0e4, 8.0e4,
     .., 2.0e5 of 2.4e5 paths (qr_Options.preview), at one exposure;
   - the lamp's edge at --aa 3, samples averaged as radiance (before) and
     as the display shows them (after, qr_RenderOptions.display), cut out
     and enlarged 6 times;
   - the textured Cornell box (scenes/cornell-checker.obj);
   - glossy blocks and a mirror floor (scenes/cornell-specular.obj), with
     and without --no-specular, at one exposure.

   Writes PPM files; the Makefile turns them into PNG (tools/ppm2png.py). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "qr_internal.h"

static const char *out = "docs/figures";
static FILE *md;

static void die(const char *msg)
{
    fprintf(stderr, "figures: %s\n", msg);
    exit(1);
}

static qr_Scene *load(const char *path)
{
    qr_Scene *s;
    qr_Error err;
    double t0 = qrU_seconds();
    if (qr_scene_load(&s, path, &err) != QR_OK) die(err.message);
    fprintf(md, "- `%s`: %zu triangles, loaded in %.2f s\n", path, s->ntriangles,
            qrU_seconds() - t0);
    return s;
}

static qr_Solution *solve_opt(const qr_Scene *s, uint64_t n, int no_specular,
                              double *seconds)
{
    qr_Solution *sol;
    qr_Error err;
    qr_Options opt = qr_options_default();
    opt.paths = n;
    opt.no_specular = no_specular;
    double t0 = qrU_seconds();
    if (qr_solve(&sol, s, &opt, &err) != QR_OK) die(err.message);
    *seconds = qrU_seconds() - t0;
    return sol;
}

static qr_Solution *solve(const qr_Scene *s, uint64_t n, double *seconds)
{
    return solve_opt(s, n, 0, seconds);
}

/* Renders sol from cam (aa, display, the exposure: NaN for automatic),
   by the Gouraud rasterizer, or with walk (the solve's options, for the
   shadow rays' importance) by the final pass, 16 shadow and 16 gather
   rays a sample; writes name.ppm under out and returns the exposure used. */
static double render(const qr_Solution *sol, const qr_Scene *s, const qr_Options *walk,
                     const qr_Camera *cam, int aa, int display, double stops,
                     const char *name, double *seconds)
{
    qr_RenderOptions ro = qr_render_options_default();
    qr_Image *img;
    qr_Error err;
    char path[512];
    ro.camera = *cam;
    ro.aa = aa;
    ro.scene = s;
    ro.display = display;
    ro.have_exposure = stops == stops;
    ro.exposure = stops;
    ro.walk = walk;
    double t0 = qrU_seconds();
    if ((walk ? qr_render_trace(&img, sol, s, &ro, &err) : qr_render(&img, sol, &ro, &err)) !=
        QR_OK)
        die(err.message);
    if (seconds) *seconds = qrU_seconds() - t0;
    double used = img->display ? img->stops : stops == stops ? stops : qr_auto_exposure(img);
    snprintf(path, sizeof path, "%s/%s.ppm", out, name);
    if (qr_image_save(img, path, used, &err) != QR_OK) die(err.message);
    qr_image_free(img);
    return used;
}

static double picture(const qr_Solution *sol, const qr_Scene *s,
                      const qr_Camera *cam, int aa, int display, double stops,
                      const char *name, double *seconds)
{
    return render(sol, s, NULL, cam, aa, display, stops, name, seconds);
}

static void traced(const qr_Solution *sol, const qr_Scene *s, const qr_Options *opt,
                   const qr_Camera *cam, int aa, double stops, const char *name,
                   double *seconds)
{
    render(sol, s, opt, cam, aa, 1, stops, name, seconds);
}

static qr_Camera camera(double ex, double ey, double ez, double ax, double ay,
                        double az, double fov, int w, int h)
{
    qr_Camera c = {{ex, ey, ez}, {ax, ay, az}, {0, 1, 0}, fov, w, h};
    return c;
}

/* ---- Figure 6 ------------------------------------------------------------ */

static void figure6(const char *scenes)
{
    char path[512];
    snprintf(path, sizeof path, "%s/conference-lit.obj", scenes);
    fprintf(md, "\n## Figure 6: the conference room\n\n");
    qr_Scene *s = load(path);
    qr_Camera cam = camera(1400, 400, -200, -600, 150, -200, 65, 640, 480);
    static const uint64_t ns[2] = {16384, 1000000};
    static const char *const names[2] = {"fig6-16384", "fig6-1e6"};
    static const char *const trace_names[2] = {"fig6-16384-trace", "fig6-1e6-trace"};
    fprintf(md, "\n| paths | solve (s) | Gouraud 640x480, --aa 2 (s) | file | final pass "
                "640x480, 16 + 16 rays (s) | file |\n|---:|---:|---:|---|---:|---|\n");
    for (int k = 0; k < 2; k++) {
        double ts, tr, tt;
        qr_Options opt = qr_options_default();
        opt.paths = ns[k];
        qr_Solution *sol = solve(s, ns[k], &ts);
        double stops = picture(sol, s, &cam, 2, 1, NAN, names[k], &tr);
        traced(sol, s, &opt, &cam, 1, stops, trace_names[k], &tt);
        fprintf(md, "| %llu | %.2f | %.2f | %s.png | %.2f | %s.png |\n",
                (unsigned long long)ns[k], ts, tr, names[k], tt, trace_names[k]);
        qr_solution_free(sol);
    }
    qr_scene_free(s);
}

/* ---- Figure 5 ------------------------------------------------------------ */

typedef struct Progress {
    const qr_Scene *s;
    qr_Camera cam;
    uint64_t total;
    double stops, t0;
} Progress;

static int on_preview(void *ud, const qr_Solution *partial, uint64_t remaining)
{
    Progress *p = ud;
    uint64_t done = p->total - remaining;
    if (done > 200000) return 0;  /* the paper's sequence ends at 2.0e5 */
    char name[64];
    snprintf(name, sizeof name, "fig5-%06llu", (unsigned long long)done);
    double tr;
    picture(partial, p->s, &p->cam, 2, 1, p->stops, name, &tr);
    fprintf(md, "| %llu | %.2f | %s.png |\n", (unsigned long long)done,
            qrU_seconds() - p->t0, name);
    return 0;
}

static void figure5(const char *scenes)
{
    char path[512];
    snprintf(path, sizeof path, "%s/cornell.obj", scenes);
    fprintf(md, "\n## Figure 5: the progressive Cornell box\n\n");
    qr_Scene *s = load(path);
    Progress p = {s, camera(278, 273, -800, 278, 273, 0, 39.3, 256, 256), 240000, 0, 0};
    /* One exposure for the whole sequence: the automatic one of the end. */
    double ts;
    qr_Solution *end = solve(s, p.total, &ts);
    qr_RenderOptions ro = qr_render_options_default();
    qr_Image *img;
    qr_Error err;
    ro.camera = p.cam;
    ro.aa = 2;
    if (qr_render(&img, end, &ro, &err) != QR_OK) die(err.message);
    p.stops = img->stops;
    qr_image_free(img);
    qr_solution_free(end);
    fprintf(md, "\nN = 240000 paths traced from N-1 down to 0, a picture (256x256, "
                "--aa 2, exposure %+.2f) after every 40000:\n\n"
                "| paths traced | seconds since the start | file |\n|---:|---:|---|\n",
            p.stops);
    qr_Options opt = qr_options_default();
    opt.paths = p.total;
    opt.preview_every = 40000;
    opt.preview = on_preview;
    opt.preview_ud = &p;
    qr_Solution *sol;
    p.t0 = qrU_seconds();
    if (qr_solve(&sol, s, &opt, &err) != QR_OK) die(err.message);
    qr_solution_free(sol);
    qr_scene_free(s);
}

/* ---- The lamp's edge, and the textured box ---------------------------------- */

/* Cuts w x h pixels at (x, y) out of the PPM file name and writes them
   enlarged k times (nearest) as name-crop. */
static void crop(const char *name, int x, int y, int w, int h, int k)
{
    char path[512];
    snprintf(path, sizeof path, "%s/%s.ppm", out, name);
    qr_Image *img, big = {.width = w * k, .height = h * k};
    qr_Error err;
    if (qr_image_load(&img, path, &err) != QR_OK) die(err.message);
    big.rgb = malloc((size_t)big.width * (size_t)big.height * 3 * sizeof *big.rgb);
    if (!big.rgb) die("out of memory");
    for (int j = 0; j < big.height; j++)
        for (int i = 0; i < big.width; i++)
            for (int c = 0; c < 3; c++) {
                /* The loaded PPM holds sRGB codes / 255: back to linear. */
                double v = img->rgb[3 * ((size_t)(y + j / k) * (size_t)img->width +
                                         (size_t)(x + i / k)) + (size_t)c];
                v = v <= 0.04045 ? v / 12.92 : pow((v + 0.055) / 1.055, 2.4);
                big.rgb[3 * ((size_t)j * (size_t)big.width + (size_t)i) + (size_t)c] = (float)v;
            }
    snprintf(path, sizeof path, "%s/%s-crop.ppm", out, name);
    if (qr_image_save(&big, path, 0, &err) != QR_OK) die(err.message);
    free(big.rgb);
    qr_image_free(img);
    snprintf(path, sizeof path, "%s/%s.ppm", out, name);
    remove(path);
}

static void lamp_and_texture(const char *scenes)
{
    char path[512];
    double ts, tr;
    snprintf(path, sizeof path, "%s/cornell.obj", scenes);
    fprintf(md, "\n## The lamp's edge at --aa 3\n\n");
    qr_Scene *s = load(path);
    qr_Solution *sol = solve(s, 1000000, &ts);
    qr_Camera cam = camera(278, 273, -800, 278, 273, 0, 39.3, 512, 512);
    double stops = picture(sol, s, &cam, 3, 1, NAN, "lamp-after", &tr);
    picture(sol, s, &cam, 3, 0, stops, "lamp-before", NULL);
    fprintf(md, "\n10^6 paths, 512x512 at --aa 3, exposure %+.2f; 64 x 24 pixels "
                "about the lamp's left end, enlarged 6 times: `lamp-before-crop.png` "
                "averages radiance, then clamps (a pixel half on the lamp is white); "
                "`lamp-after-crop.png` averages the clamped samples.\n", stops);
    crop("lamp-before", 190, 52, 64, 24, 6);
    crop("lamp-after", 190, 52, 64, 24, 6);
    qr_solution_free(sol);
    qr_scene_free(s);

    snprintf(path, sizeof path, "%s/cornell-checker.obj", scenes);
    fprintf(md, "\n## The textured Cornell box\n\n");
    s = load(path);
    sol = solve(s, 4000000, &ts);
    picture(sol, s, &cam, 3, 1, NAN, "cornell-checker", &tr);
    fprintf(md, "\n4 x 10^6 paths: solve %.2f s, picture 512x512 at --aa 3 %.2f s "
                "(`cornell-checker.png`).\n", ts, tr);
    qr_solution_free(sol);
    qr_scene_free(s);
}

/* ---- Specular surfaces ([Kel96] 3.2) --------------------------------------------- */

static void specular(const char *scenes)
{
    char path[512];
    double ts, tr, ts2;
    snprintf(path, sizeof path, "%s/cornell-specular.obj", scenes);
    fprintf(md, "\n## Glossy blocks and a mirror floor\n\n");
    qr_Scene *s = load(path);
    qr_Camera cam = camera(278, 273, -800, 278, 273, 0, 39.3, 512, 512);
    qr_Solution *sol = solve(s, 4000000, &ts);
    double stops = picture(sol, s, &cam, 3, 1, NAN, "cornell-specular", &tr);
    qr_Solution *diffuse = solve_opt(s, 4000000, 1, &ts2);
    picture(diffuse, s, &cam, 3, 1, stops, "cornell-specular-off", NULL);
    qr_Options opt = qr_options_default();
    opt.paths = 4000000;
    double tt;
    traced(sol, s, &opt, &cam, 2, stops, "cornell-specular-trace", &tt);
    fprintf(md, "\n4 x 10^6 paths, 512x512 at --aa 3, both at exposure %+.2f: "
                "`cornell-specular.png` (solve %.2f s) and the same scene with "
                "`--no-specular` (`cornell-specular-off.png`, %.2f s); the final pass "
                "of the first, --aa 2 with 16 shadow and 16 gather rays "
                "(`cornell-specular-trace.png`, %.2f s): its floor mirrors the room.\n",
            stops, ts, ts2, tt);
    qr_solution_free(sol);
    qr_solution_free(diffuse);
    qr_scene_free(s);
}

int main(int argc, char **argv)
{
    const char *scenes = "scenes";
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--out") && i + 1 < argc) out = argv[++i];
        else if (!strcmp(argv[i], "--scenes") && i + 1 < argc) scenes = argv[++i];
        else die("usage: figures [--out DIR] [--scenes DIR]");
    }
    mkdir(out, 0777);
    char path[512];
    snprintf(path, sizeof path, "%s/figures.md", out);
    md = fopen(path, "w");
    if (!md) die("cannot write figures.md");
    fprintf(md, "# The figures (make figures)\n\nWritten by experiments/figures.c "
                "on a %d-CPU machine, the default walk (halton-scrambled, absorb).\n"
                "Times are wall-clock seconds.\n\n", (int)sysconf(_SC_NPROCESSORS_ONLN));
    figure6(scenes);
    figure5(scenes);
    lamp_and_texture(scenes);
    specular(scenes);
    fclose(md);
    return 0;
}
