#!/bin/sh
# tests/crosscheck.sh - `make crosscheck`: the same table bytes from every
# compiler and optimization, and from aarch64 under qemu where a cross
# compiler and qemu-aarch64 are installed (Debian: gcc-aarch64-linux-gnu,
# libc6-dev-arm64-cross, qemu-user). Each build solves the Cornell box with
# 10^5 paths of the paper's method (plain Halton, the paper's walk) and of
# the defaults; the SHA-256 of
# each table without the _seconds and threads lines must be
# tests/cornell-1e5.sha256's and tests/cornell-1e5-default.sha256's. The
# random sequence, the textured Cornell box and the atrium under the sky
# and a disk sun must give the first build's bytes.
set -u
cd "$(dirname "$0")/.."
want=$(cat tests/cornell-1e5.sha256)
want_default=$(cat tests/cornell-1e5-default.sha256)
src="main.c util.c decimal.c inflate.c png.c jpeg.c halton.c bvh.c elements.c ppm.c texture.c scene.c obj.c raster.c camera.c mesh.c outside.c walk.c qmcrad.c table.c compare.c particles.c partial.c trace.c"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
bad=0 ran=0
check() {  # name, then the command that runs the build's qmcrad
    name=$1; shift
    got=$("$@" -q -n 1e5 --seq halton --walk paper --elements - scenes/cornell.obj 2>/dev/null |
          grep -v '_seconds\|^# threads' | sha256sum | cut -d' ' -f1)
    got_default=$("$@" -q -n 1e5 --elements - scenes/cornell.obj 2>/dev/null |
          grep -v '_seconds\|^# threads' | sha256sum | cut -d' ' -f1)
    # drand48 and the absorbing walk's deep numbers: the same as the first build's
    got_random=$("$@" -q -n 1e5 --seq random --seed 3 --elements - scenes/cornell.obj 2>/dev/null |
          grep -v '_seconds\|^# threads' | sha256sum | cut -d' ' -f1)
    [ -n "${want_random:-}" ] || want_random=$got_random
    # a textured scene (a PNG decoded, sRGB by pow, exact means): likewise
    got_tex=$("$@" -q -n 1e5 --elements - scenes/cornell-checker.obj 2>/dev/null |
          grep -v '_seconds\|^# threads' | sha256sum | cut -d' ' -f1)
    [ -n "${want_tex:-}" ] || want_tex=$got_tex
    # the sky and a disk sun (libm's sin and tan in its disk) over a JPEG floor
    got_out=$("$@" -q -n 1e5 --sky 0.5,0.6,0.8 --sun 1,1.1,0.35 --sun-radius 2 --elements - \
          scenes/atrium.obj 2>/dev/null | grep -v '_seconds\|^# threads' | sha256sum | cut -d' ' -f1)
    [ -n "${want_out:-}" ] || want_out=$got_out
    ran=$((ran + 1))
    if [ "$got" = "$want" ] && [ "$got_default" = "$want_default" ] &&
       [ "$got_random" = "$want_random" ] && [ "$got_tex" = "$want_tex" ] &&
       [ "$got_out" = "$want_out" ]; then
        echo "same   $name"
    else
        echo "DIFFER $name: $got $got_default $got_random $got_tex $got_out"; bad=$((bad + 1))
    fi
}
for cc in gcc clang; do
    command -v $cc >/dev/null 2>&1 || { echo "skip   $cc: not installed"; continue; }
    for flags in "-O0" "-O2" "-O3 -march=native" "-O3 -march=native -std=gnu11"; do
        exe="$tmp/q-$cc-$(echo $flags | tr -c 'a-zA-Z0-9' _)"
        std=-std=c11
        case "$flags" in *gnu11*) std= ;; esac
        if $cc $std -D_POSIX_C_SOURCE=200809L $flags -o "$exe" $src -lm -lpthread 2>"$tmp/log"; then
            check "$cc $flags" "$exe"
        else
            echo "FAILED $cc $flags: $(head -3 "$tmp/log")"; bad=$((bad + 1))
        fi
    done
done
if command -v aarch64-linux-gnu-gcc >/dev/null 2>&1 && command -v qemu-aarch64 >/dev/null 2>&1; then
    exe="$tmp/q-aarch64"
    if aarch64-linux-gnu-gcc -std=c11 -D_POSIX_C_SOURCE=200809L -O2 -static -o "$exe" $src -lm -lpthread 2>"$tmp/log"; then
        check "aarch64-linux-gnu-gcc -O2 -static, under qemu-aarch64" qemu-aarch64 "$exe"
    else
        echo "FAILED aarch64: $(head -3 "$tmp/log")"; bad=$((bad + 1))
    fi
else
    echo "skip   aarch64: aarch64-linux-gnu-gcc or qemu-aarch64 not installed"
fi
echo "$ran builds, $bad differ or failed; references $want (halton), $want_default (default)"
[ "$bad" -eq 0 ]
