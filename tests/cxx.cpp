// The public header must compile as C++ (extern "C", no C-only syntax).
#include "qmcrad.h"

int main()
{
    qr_Options opt = qr_options_default();
    qr_Error err;
    qr_Scene *scene = 0;
    (void)err;
    (void)scene;
    return opt.paths == 0;
}
