#!/bin/sh
# tools/refs.sh - the golden tables of ref/ (make refs): each bundled scene
# solved with error bars, 16 replicas of the default walk (halton-scrambled,
# the absorbing walk, specular where the scene has Ks), one element per
# triangle, seeds 10^6 .. 10^6 + 15 (no test uses them), 10^8 paths; the
# table gzipped (gzip -9n: the same bytes for the same table) and renamed
# into place. Times are printed; about 5 minutes on 2 cores.
set -eu
cd "$(dirname "$0")/.."
N=${REFS_PATHS:-1e8}
for scene in ${REFS_SCENES:-cornell cornell-specular cornell-checker box-plus-z box-minus-z box-spheres squares furnace conference-lit}; do
    out=ref/$scene.elements.gz
    t0=$(date +%s)
    ./qmcrad -q -n "$N" --replicas 16 --seed 1000000 --max-edge 0 \
        --elements "ref/.$scene.elements" "scenes/$scene.obj"
    gzip -9n -c "ref/.$scene.elements" > "ref/.$scene.elements.gz"
    rm -f "ref/.$scene.elements"
    mv "ref/.$scene.elements.gz" "$out"
    echo "$out: $(wc -c < "$out") bytes, $(( $(date +%s) - t0 )) s"
done
