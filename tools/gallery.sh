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
    echo "solution (16 shadow and 16 gather rays a pixel)."
    echo
} > "$md"
for s in cornell box-plus-z box-minus-z box-spheres cornell-specular cornell-checker conference-lit; do
    log=$(./qmcrad -o "$out/$s.ppm" "scenes/$s.obj" 2>&1 | grep -v "^qmcrad: warning")
    python3 tools/ppm2png.py "$out/$s.ppm" "$out/$s.png" && rm "$out/$s.ppm"
    tlog=$(./qmcrad --render trace -o "$out/$s-trace.ppm" "scenes/$s.obj" 2>&1 |
           grep "final pass\|the job")
    python3 tools/ppm2png.py "$out/$s-trace.ppm" "$out/$s-trace.png" && rm "$out/$s-trace.ppm"
    {
        echo "## $s"
        echo
        echo "![$s]($s.png) ![$s, the final pass]($s-trace.png)"
        echo
        echo "$log" | sed 's/^/    /'
        echo
        echo "With \`--render trace\`:"
        echo
        echo "$tlog" | sed 's/^/    /'
        echo
    } >> "$md"
done
mv "$md" "$out/gallery.md"
