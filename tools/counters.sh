#!/bin/sh
# counters.sh - `make counters`: instructions, simulated cache misses and
# branch mispredictions per ray, qmcrad's caster against Embree 3's
# rtcIntersect1 on the same rays, counted by valgrind's callgrind (this
# machine's perf has no hardware counters: docs/PERFORMANCE.md). Each
# function is counted alone (--toggle-collect) and divided by its calls,
# which the bench prints. Under valgrind, Embree takes its AVX2 code (the
# CPU valgrind presents has no AVX-512), and the cache is valgrind's model
# (D1 and LL as the host reports them), not the hardware's.
set -e
rays=${RAYS:-20000}
bench=${BENCH:-./bench/bench}    # another build of the bench to count
casters=${CASTERS:-"qrB_intersect rtcIntersect1"}
out=${TMPDIR:-/tmp}/qmcrad-counters.$$
mkdir -p "$out"
trap 'rm -rf "$out"' EXIT
printf '%-11s %-7s %-8s %9s %9s %9s %9s %9s\n' scene rays caster instr D1-miss LL-miss br-miss branches
for scene in cornell room1e6 conference; do
    for kind in 0 1 2; do
        for fn in $casters; do
            valgrind --tool=callgrind --callgrind-out-file="$out/cg" --toggle-collect=$fn \
                --cache-sim=yes --branch-sim=yes "$bench" --rays "$rays" --cast $kind \
                scenes/conference-lit.obj $scene > "$out/stdout" 2> "$out/stderr"
            calls=$(sed -n "s/.*calls qrB_intersect \([0-9]*\) rtcIntersect1 \([0-9]*\).*/\1 \2/p" "$out/stdout")
            n=$(echo $calls | cut -d' ' -f$([ $fn = qrB_intersect ] && echo 1 || echo 2))
            [ -n "$n" ] && [ "$n" -gt 0 ] || continue
            callgrind_annotate "$out/cg" 2>/dev/null | grep 'PROGRAM TOTALS' | tr -d , |
                awk -v s=$scene -v k=$kind -v f=$fn -v n="$n" '{
                    # Ir Dr Dw I1mr D1mr D1mw ILmr DLmr DLmw Bc Bcm Bi Bim, each
                    # but the first followed by its share in parentheses
                    split("", v); m = 0
                    for (i = 1; i <= NF; i++) if ($i ~ /^[0-9]+$/ || $i == ".") v[++m] = ($i == "." ? 0 : $i)
                    kinds[0] = "random"; kinds[1] = "bounce"; kinds[2] = "walk"
                    printf "%-11s %-7s %-8s %9.0f %9.2f %9.3f %9.2f %9.1f\n", s, kinds[k],
                        f == "qrB_intersect" ? "qmcrad" : "embree", v[1] / n,
                        (v[5] + v[6]) / n, (v[8] + v[9]) / n, (v[11] + v[13]) / n, (v[10] + v[12]) / n
                }'
        done
    done
done
