#!/usr/bin/python3
"""tools/mkjpeg.py - the JPEG fixtures of tests/jpeg, made by encoders that
are not qmcrad's: Python's PIL (Debian's python3-pil) and libjpeg-turbo's
cjpeg; beside each, what libjpeg's djpeg decodes it to (its defaults: the
accurate integer IDCT, fancy upsampling), which the tests hold qmcrad's
decoder to. And the TGA fixtures of tests/tga, written by PIL: every type
and depth qmcrad reads, both origins, with the pixels they hold as PNM. Run from the repository root: /usr/bin/python3 tools/mkjpeg.py
(needs python3-pil and libjpeg-turbo-progs; the fixtures are checked in,
so make test needs neither)."""
import math
import os
import subprocess

from PIL import Image

OUT = "tests/jpeg"


def picture(w, h):
    """Smooth gradients, hard edges and fine detail: every kind of block."""
    im = Image.new("RGB", (w, h))
    px = im.load()
    for y in range(h):
        for x in range(w):
            r = int(127 + 120 * math.sin(x / 5.0) * math.cos(y / 7.0))
            g = (x * 255) // max(1, w - 1)
            b = 255 if (x // 6 + y // 6) % 2 else 30
            if (x - w / 2) ** 2 + (y - h / 2) ** 2 < (min(w, h) / 3) ** 2:
                r, g = 250 - r // 2, (g * 7 + 13 * y) % 256
            px[x, y] = (r, g, b)
    return im


def cjpeg(src, dst, *args):
    subprocess.run(["cjpeg", *args, "-outfile", dst, src], check=True)


def main():
    os.makedirs(OUT, exist_ok=True)
    base = picture(53, 37)  # odd sizes: partial MCUs on both edges
    base.save(f"{OUT}/src.ppm")
    grey = base.convert("L")
    grey.save(f"{OUT}/src.pgm")
    made = []

    def pil(name, im, **kw):
        im.save(f"{OUT}/{name}.jpg", "JPEG", **kw)
        made.append(name)

    pil("pil-444", base, quality=90, subsampling=0)
    pil("pil-422", base, quality=85, subsampling=1)
    pil("pil-420", base, quality=75, subsampling=2)
    pil("pil-420-progressive", base, quality=80, subsampling=2, progressive=True)
    pil("pil-grey", grey, quality=80)
    pil("pil-grey-progressive", grey, quality=70, progressive=True)
    for name, args in [
        ("cjpeg-411", ["-sample", "4x1,1x1,1x1"]),
        ("cjpeg-440", ["-sample", "1x2,1x1,1x1"]),
        ("cjpeg-420-restart", ["-sample", "2x2,1x1,1x1", "-restart", "1"]),
        ("cjpeg-444-restart-blocks", ["-sample", "1x1,1x1,1x1", "-restart", "5B"]),
        ("cjpeg-progressive-restart", ["-progressive", "-restart", "2"]),
        ("cjpeg-progressive-444", ["-progressive", "-sample", "1x1,1x1,1x1"]),
        ("cjpeg-optimize", ["-optimize", "-quality", "95"]),
        ("cjpeg-q16bit", ["-quality", "3"]),  # steps past 255: 16-bit tables
        ("cjpeg-rgb", ["-rgb", "-quality", "90"]),  # Adobe transform 0
    ]:
        cjpeg(f"{OUT}/src.ppm", f"{OUT}/{name}.jpg", *args)
        made.append(name)
    cjpeg(f"{OUT}/src.pgm", f"{OUT}/cjpeg-grey-restart.jpg", "-restart", "1")
    made.append("cjpeg-grey-restart")
    cjpeg(f"{OUT}/src.ppm", f"{OUT}/arith.jpg", "-arithmetic")
    cjpeg(f"{OUT}/src.ppm", f"{OUT}/cmyk-src.jpg")
    for name in made:
        subprocess.run(["djpeg", "-outfile", f"{OUT}/{name}.pnm", f"{OUT}/{name}.jpg"], check=True)
    # A CMYK JPEG (PIL writes Adobe CMYK): refused.
    Image.new("CMYK", (16, 16), (10, 20, 30, 40)).save(f"{OUT}/cmyk.jpg", "JPEG")
    os.remove(f"{OUT}/cmyk-src.jpg")
    os.remove(f"{OUT}/src.ppm")
    os.remove(f"{OUT}/src.pgm")
    with open(f"{OUT}/list.txt", "w") as f:
        f.write("\n".join(made) + "\n")



def tga():
    out = "tests/tga"
    os.makedirs(out, exist_ok=True)
    rgb = picture(21, 13)
    rgba = rgb.copy()
    rgba.putalpha(Image.linear_gradient("L").resize((21, 13)))
    grey = rgb.convert("L")
    rgb.save(f"{out}/rgb.ppm")
    grey.save(f"{out}/grey.pgm")
    for name, im in [("rgb", rgb), ("rgba", rgba), ("grey", grey)]:
        for rle in (0, 1):
            for top in (0, 1):
                kw = {"orientation": 1 if top else -1}
                if rle:
                    kw["compression"] = "tga_rle"
                im.save(f"{out}/{name}{'-rle' if rle else ''}{'-top' if top else ''}.tga", **kw)
    # A colour-mapped one (refused) and a 16-bit one (refused).
    rgb.convert("P").save(f"{out}/palette.tga")


main()
tga()
