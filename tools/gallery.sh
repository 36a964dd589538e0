#!/bin/sh
# tools/gallery.sh - docs/gallery: what a newcomer gets with no flags at all
# (`qmcrad -o x.ppm SCENE`, 10^6 paths, the default camera, display mesh
# and exposure), for the bundled scenes; run by `make gallery` from the
# repository's root. Writes docs/gallery/*.png and docs/gallery/gallery.md
# with the summary line of each run.
set -eu
out=docs/gallery
mkdir -p "$out"
md="$out/gallery.md.tmp"
{
    echo "# Gallery: the defaults alone"
    echo
    echo "Each picture is \`qmcrad -o NAME.ppm scenes/NAME.obj\` and nothing else"
    echo "(10^6 paths; \`make gallery\` remakes them), with what its run printed."
    echo
} > "$md"
for s in cornell box-plus-z box-minus-z box-spheres cornell-specular cornell-checker conference-lit; do
    log=$(./qmcrad -o "$out/$s.ppm" "scenes/$s.obj" 2>&1 | grep -v "^qmcrad: warning")
    python3 tools/ppm2png.py "$out/$s.ppm" "$out/$s.png" && rm "$out/$s.ppm"
    {
        echo "## $s"
        echo
        echo "![$s]($s.png)"
        echo
        echo "$log" | sed 's/^/    /'
        echo
    } >> "$md"
done
mv "$md" "$out/gallery.md"
