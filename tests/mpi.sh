#!/bin/sh
# tests/mpi.sh - qmcrad-mpi (make mpi), which runs qmcrad's command line on
# every rank, against qmcrad on one process: the tables byte for byte but
# for the _seconds lines (the Cornell box, both walks, 1 to 3 ranks; its
# specular variant; replicas; --max-edge and --subdiv), the picture and the
# mesh byte for byte, the partial of a shard; then what it refuses, each
# with qmcrad's status: options without a meaning across ranks (2, by
# name), bad numbers (2), an output that is an input or two outputs one
# file (2, before any work), a missing folder (1), -q silent. Run by make
# test where mpicc and mpirun are installed (Debian: libopenmpi-dev,
# openmpi-bin).
set -u
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
run="mpirun --oversubscribe"
[ "$(id -u)" = 0 ] && run="$run --allow-run-as-root"
bad=0
ok() { echo "mpi: $1"; }
no() { echo "mpi: FAIL: $1"; bad=1; }
# same_table A B: equal but for the lines that hold times (and a partial's
# checksum, which covers them).
same_table() {
    [ "$(grep -av '_seconds\|checksum' "$1")" = "$(grep -av '_seconds\|checksum' "$2")" ]
}
for case in "cornell absorb 1 2 3" "cornell paper 2 3" "cornell-specular absorb 3"; do
    set -- $case
    scene=$1 walk=$2
    shift 2
    ./qmcrad -q -n 100000 -j 1 --walk $walk --elements "$tmp/one" scenes/$scene.obj || bad=1
    for r in "$@"; do
        $run -n $r ./qmcrad-mpi -q -n 100000 -j 1 --walk $walk --elements "$tmp/mpi$r" \
            scenes/$scene.obj || { no "$r ranks failed"; continue; }
        if same_table "$tmp/one" "$tmp/mpi$r"; then
            ok "$scene, $walk walk, $r ranks: the one-process table"
        else no "$scene, $walk walk, $r ranks: DIFFERS"; fi
    done
done

# The rest of qmcrad's command line, one process against 2 or 3 ranks.
for opts in "-n 64000 --replicas 4" "-n 50000 --max-edge 40" "-n 50000 --subdiv 2 -j 2" \
            "-n 50000 --sky 0.5,0.6,0.7 --sun 1,2,-3 --sun-radius 1"; do
    ./qmcrad -q $opts --elements "$tmp/one" scenes/cornell.obj || bad=1
    $run -n 3 ./qmcrad-mpi -q $opts --elements "$tmp/mpi" scenes/cornell.obj &&
        same_table "$tmp/one" "$tmp/mpi" && ok "$opts, 3 ranks: the one-process table" ||
        no "$opts, 3 ranks: DIFFERS"
done
for out in pic.ppm mesh.ply; do
    ./qmcrad -q -n 40000 --size 64x48 --aa 2 -o "$tmp/one-$out" scenes/cornell.obj || bad=1
    $run -n 2 ./qmcrad-mpi -q -n 40000 --size 64x48 --aa 2 -o "$tmp/mpi-$out" \
        scenes/cornell.obj && cmp -s "$tmp/one-$out" "$tmp/mpi-$out" &&
        ok "-o $out (the automatic display mesh), 2 ranks: the same bytes" ||
        no "-o $out, 2 ranks: DIFFERS"
done
./qmcrad -q -n 60000 --paths 10000:40000 --partial "$tmp/one.part" scenes/cornell.obj
$run -n 3 ./qmcrad-mpi -q -n 60000 --paths 10000:40000 --partial "$tmp/mpi.part" \
    scenes/cornell.obj && same_table "$tmp/one.part" "$tmp/mpi.part" &&
    ok "--paths 10000:40000 --partial, 3 ranks: the one-process partial" ||
    no "--partial of a shard, 3 ranks: DIFFERS"

# Refusals: status and message as qmcrad's, before any work.
cp scenes/cornell.obj scenes/cornell.mtl "$tmp/"
expect() {  # status, the message's words, then the arguments
    want=$1 words=$2
    shift 2
    $run -n 2 ./qmcrad-mpi "$@" > "$tmp/out" 2>&1
    st=$?
    if [ $st = "$want" ] && grep -q -- "$words" "$tmp/out"; then
        ok "status $st, '$words': $*"
    else
        no "$* gave status $st, not $want with '$words': $(head -c 300 "$tmp/out")"
    fi
}
expect 2 "--save-state is not for several" -n 1000 --save-state "$tmp/s" "$tmp/cornell.obj"
expect 2 "--resume is not for several" --resume "$tmp/s" "$tmp/cornell.obj"
expect 2 "--preview-every is not for several" -n 1000 --preview-every 100 -o "$tmp/p.ppm" "$tmp/cornell.obj"
expect 2 "run qmcrad diff" diff "$tmp/a" "$tmp/b"
expect 2 "-n: 'abc'" -n abc "$tmp/cornell.obj"
expect 2 "-n: '-5'" -n -5 "$tmp/cornell.obj"
expect 2 "-n: '1e30'" -n 1e30 "$tmp/cornell.obj"
expect 2 "fewer paths than ranks" -n 1 "$tmp/cornell.obj"
expect 2 "is the input" --elements "$tmp/cornell.obj" "$tmp/cornell.obj"
expect 2 "is the input" --elements "$tmp/cornell.mtl" "$tmp/cornell.obj"
expect 2 "are the same file" --elements "$tmp/x" -o "$tmp/x" "$tmp/cornell.obj"
expect 1 "cannot write" --elements "$tmp/no/such/folder" "$tmp/cornell.obj"
expect 2 "unknown option" --frobnicate "$tmp/cornell.obj"
cmp -s scenes/cornell.obj "$tmp/cornell.obj" && cmp -s scenes/cornell.mtl "$tmp/cornell.mtl" &&
    ok "the scene and its library untouched" || no "an input was written over"
$run -n 2 ./qmcrad-mpi -q -n 1000 --elements "$tmp/q" "$tmp/cornell.obj" > "$tmp/out" 2>&1
[ $? = 0 ] && [ ! -s "$tmp/out" ] && ok "-q: nothing on stderr" || no "-q printed: $(cat "$tmp/out")"
exit $bad
