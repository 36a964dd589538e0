/* cli.h - the qmcrad command line (main.c) as a function, for the programs
   that run it: qmcrad itself, and qmcrad-mpi, which runs the same command
   line on every process of an MPI job (mpi/qmcrad-mpi.c). Not part of the
   library. */
#ifndef QMCRAD_CLI_H
#define QMCRAD_CLI_H

#include "qmcrad.h"

/* The processes of one job: this one's rank of size. agree returns the
   largest rc of all ranks' (an all-reduce), so that every rank takes the
   same branch; combine is qr_Options.combine. The first rank alone
   checks and writes the outputs and prints progress and the summary. */
typedef struct qrC_Ranks {
    int rank, size;
    int (*agree)(void *ud, int rc);
    int (*combine)(void *ud, qr_Solution *sol);
    void *ud;
} qrC_Ranks;

/* qmcrad's main: argc and argv as given to it, ranks NULL for one process.
   The exit status: 0 ok, 1 bad input or a failed write, 2 bad usage. */
int qrC_main(int argc, char **argv, const qrC_Ranks *ranks);

#endif
