#!/bin/sh
# tools/gallery.sh - docs/gallery: what a newcomer gets with no flags at all
# (`qmcrad -o x.ppm SCENE`, 10^6 paths, the default camera, display mesh
# and exposure), for the bundled scenes, and beside each the final pass
# (`--render trace`) of the same solve; run by `make gallery` from the
# repository's root. Writes docs/gallery/*.png and docs/gallery/gallery.md
# with the summary lines of each run.
set -eu
out=docs/gallery
mkdir -p "$out"
md="$out/gallery.md.tmp"
{
    echo "# Gallery: the defaults alone"
    echo
    echo "Each picture is \`qmcrad -o NAME.ppm scenes/NAME.obj\` and nothing else"
    echo "(10^6 paths; \`make gallery\` remakes them), with what its run printed;"
    echo "beside it, the same with \`--render trace\`: the final pass over the same"
    echo "solution (16 shadow and 16 gather rays a pixel). The atrium is lit from"
    echo "outside alone, so it needs its light on the command line (shown under"
    echo "it), and its final pass more gather rays: most of its light comes"
    echo "through openings that few of 16 gather rays find."
    echo
} > "$md"
atrium="-n 1.6e7 --max-edge 0.5 --sky 0.5,0.6,0.8 --sun 1,1.1,0.35 --sun-irradiance 9,8.5,7.5 --eye 0.8,1.7,0.8 --at 9,1,7"
for entry in cornell box-plus-z box-minus-z box-spheres cornell-specular cornell-checker \
             conference-lit "atrium|$atrium|--gather 128 --shadow 4"; do
    s=${entry%%|*}
    flags=$(echo "$entry|" | cut -d'|' -f2)
    tflags=$(echo "$entry||" | cut -d'|' -f3)
    log=$(./qmcrad $flags -o "$out/$s.ppm" "scenes/$s.obj" 2>&1 | grep -v "^qmcrad: warning")
    python3 tools/ppm2png.py "$out/$s.ppm" "$out/$s.png" && rm "$out/$s.ppm"
    tlog=$(./qmcrad $flags --render trace $tflags -o "$out/$s-trace.ppm" "scenes/$s.obj" 2>&1 |
           grep "final pass\|the job")
    python3 tools/ppm2png.py "$out/$s-trace.ppm" "$out/$s-trace.png" && rm "$out/$s-trace.ppm"
    {
        echo "## $s"
        echo
        echo "![$s]($s.png) ![$s, the final pass]($s-trace.png)"
        echo
        [ -n "$flags" ] && echo "\`qmcrad $flags -o $s.ppm scenes/$s.obj\`" && echo
        echo "$log" | sed 's/^/    /'
        echo
        echo "With \`--render trace${tflags:+ $tflags}\`:"
        echo
        echo "$tlog" | sed 's/^/    /'
        echo
    } >> "$md"
done
mv "$md" "$out/gallery.md"
