/* solve.h - what the OBJ and MTL harnesses do with a scene that loads:
   solve it with a few paths, so that odd geometry and materials reach the
   BVH and the walk, then free it. Scenes of more than 2000 triangles are
   only loaded, to keep each run short. */
#ifndef QR_FUZZ_SOLVE_H
#define QR_FUZZ_SOLVE_H

#include "qmcrad.h"

static void solve_and_free(qr_Scene *s)
{
    if (s->ntriangles <= 2000) {
        qr_Options opt = qr_options_default();
        qr_Solution *sol;
        qr_Error err;
        opt.paths = 16;
        opt.threads = 1;
        if (qr_solve(&sol, s, &opt, &err) == QR_OK) qr_solution_free(sol);
    }
    qr_scene_free(s);
}

#endif
