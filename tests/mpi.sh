#!/bin/sh
# tests/mpi.sh - qmcrad-mpi (make mpi) with 1, 2 and 3 ranks against the
# one-process table, byte for byte but for the _seconds lines: the Cornell
# box (the absorbing walk on 1, 2, 3 ranks, the paper's on 2 and 3) and its
# specular variant (3 ranks). Run by make test where
# mpicc and mpirun are installed (Debian: libopenmpi-dev, openmpi-bin).
set -u
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
run="mpirun --oversubscribe"
[ "$(id -u)" = 0 ] && run="$run --allow-run-as-root"
bad=0
for case in "cornell absorb 1 2 3" "cornell paper 2 3" "cornell-specular absorb 3"; do
    set -- $case
    scene=$1 walk=$2
    shift 2
    ./qmcrad -q -n 100000 -j 1 --walk $walk --elements "$tmp/one" scenes/$scene.obj || bad=1
    for r in "$@"; do
        $run -n $r ./qmcrad-mpi -n 100000 -j 1 --walk $walk --elements "$tmp/mpi$r" \
            scenes/$scene.obj 2>/dev/null || { echo "mpi: $r ranks failed"; bad=1; continue; }
        if [ "$(grep -v _seconds "$tmp/one")" = "$(grep -v _seconds "$tmp/mpi$r")" ]; then
            echo "mpi: $scene, $walk walk, $r ranks: the one-process table"
        else
            echo "mpi: $scene, $walk walk, $r ranks: DIFFERS"; bad=1
        fi
    done
done
exit $bad
