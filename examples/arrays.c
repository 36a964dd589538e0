/* examples/arrays.c - qmcrad embedded in a program: a scene built from
   arrays, solved, a few values printed. It links only libqmcrad.a (make
   lib) and the public header:

       cc -std=c11 -I. examples/arrays.c libqmcrad.a -lm -lpthread

   Two unit squares face each other at distance 1: the lower one emits
   radiance 1 (power pi), the upper one is black. The power arriving on the
   upper one is pi F, F the form factor of two parallel unit squares at
   distance 1, 0.1998 (Hottel's closed form, computed below). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "qmcrad.h"

#define PI 3.14159265358979323846

/* The form factor between parallel a x b rectangles at distance c. */
static double parallel_squares(double a, double b, double c)
{
    double x = a / c, y = b / c, p = 1 + x * x, q = 1 + y * y;
    return 2 / (PI * x * y) *
           (0.5 * log(p * q / (p + q - 1)) + x * sqrt(q) * atan(x / sqrt(q)) +
            y * sqrt(p) * atan(y / sqrt(p)) - x * atan(x) - y * atan(y));
}

int main(void)
{
    static const double v[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                   {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    static const qr_Triangle t[4] = {
        {{0, 1, 2}, 0}, {{0, 2, 3}, 0},   /* the lamp, facing +z */
        {{4, 6, 5}, 1}, {{4, 7, 6}, 1}};  /* the black square, facing -z */
    qr_Material m[2];
    memset(m, 0, sizeof m);
    strcpy(m[0].name, "lamp");
    m[0].ke[0] = m[0].ke[1] = m[0].ke[2] = 1;
    strcpy(m[1].name, "black");

    qr_Error err;
    qr_Scene *scene = NULL;
    qr_Solution *sol = NULL;
    qr_Options opt = qr_options_default();
    opt.paths = 200000;
    if (qr_scene_new(&scene, "squares", v, 8, t, 4, m, 2, &err) != QR_OK ||
        qr_solve(&sol, scene, &opt, &err) != QR_OK) {
        fprintf(stderr, "%s\n", err.message);
        qr_scene_free(scene);
        return 1;
    }
    double phi = sol->elements[2].phi[0] + sol->elements[3].phi[0];
    double exact = PI * parallel_squares(1, 1, 1);
    printf("emitted %.6f W, %llu paths, %llu rays\n", sol->emitted[0],
           (unsigned long long)sol->paths, (unsigned long long)sol->rays);
    printf("arriving on the black square: %.6f W (exact %.6f W, %+.3f%%)\n",
           phi, exact, 100 * (phi / exact - 1));
    qr_solution_free(sol);
    qr_scene_free(scene);
    return 0;
}
