#!/usr/bin/env python3
"""Writes the texture fixtures of tests/png/ with Python's zlib and struct (an
encoder independent of qmcrad's decoder): PNG files of every colour type and
bit depth, plain and Adam7, their scanlines filtered with all five filters;
PNM and PFM files; and hostile PNGs that must be refused. Every good image
holds the pattern sample(x, y, c) below, which tests/test.c computes again.
Deterministic: run it again and the files are the same bytes."""
import os, struct, zlib

here = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'tests', 'png')
os.makedirs(here, exist_ok=True)

def sample(x, y, c, maxval):
    """The pattern: test.c's png_pattern."""
    return (x * 7 + y * 13 + c * 29 + x * y) % (maxval + 1)

def palette_entry(k):
    return ((k * 37) % 256, (k * 91 + 5) % 256, (k * 53 + 11) % 256)

def chunk(kind, data):
    return struct.pack('>I', len(data)) + kind + data + \
        struct.pack('>I', zlib.crc32(kind + data) & 0xffffffff)

def pack_row(values, depth):
    """Samples of one row to bytes, most significant bits first."""
    if depth == 16:
        return b''.join(struct.pack('>H', v) for v in values)
    if depth == 8:
        return bytes(values)
    out, acc, nbits = bytearray(), 0, 0
    for v in values:
        acc = (acc << depth) | v
        nbits += depth
        if nbits == 8:
            out.append(acc)
            acc, nbits = 0, 0
    if nbits:
        out.append(acc << (8 - nbits))
    return bytes(out)

def paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    return a if pa <= pb and pa <= pc else b if pb <= pc else c

def filter_row(kind, row, prev, bpp):
    out = bytearray()
    for i, x in enumerate(row):
        a = row[i - bpp] if i >= bpp else 0
        b = prev[i]
        c = prev[i - bpp] if i >= bpp else 0
        pred = [0, a, b, (a + b) // 2, paeth(a, b, c)][kind]
        out.append((x - pred) & 255)
    return bytes([kind]) + bytes(out)

ADAM7 = [(0, 8, 0, 8), (4, 8, 0, 8), (0, 4, 4, 8), (2, 4, 0, 4),
         (0, 2, 2, 4), (1, 2, 0, 2), (0, 1, 1, 2)]

def scanlines(w, h, ctype, depth, interlace, npal):
    spp = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[ctype]
    maxval = (1 << depth) - 1
    bpp = max(1, spp * depth // 8)
    passes = ADAM7 if interlace else [(0, 1, 0, 1)]
    raw, n = b'', 0
    for (x0, dx, y0, dy) in passes:
        xs, ys = list(range(x0, w, dx)), list(range(y0, h, dy))
        if not xs or not ys:
            continue
        prev = bytes(len(pack_row([0] * len(xs) * spp, depth)))
        for y in ys:
            if ctype == 3:
                vals = [(x + 2 * y) % npal for x in xs]
            else:
                vals = [sample(x, y, c, maxval) for x in xs for c in range(spp)]
            row = pack_row(vals, depth)
            raw += filter_row(n % 5, row, prev, bpp)
            prev = row
            n += 1
    return raw

def png(w, h, ctype, depth, interlace=0, npal=0, level=9, split=0):
    ihdr = struct.pack('>IIBBBBB', w, h, depth, ctype, 0, 0, interlace)
    out = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', ihdr)
    out += chunk(b'tEXt', b'Comment\0made by tools/mkpng.py')
    if ctype == 3:
        out += chunk(b'PLTE', b''.join(bytes(palette_entry(k)) for k in range(npal)))
    data = zlib.compress(scanlines(w, h, ctype, depth, interlace, npal), level)
    if split:  # several IDAT chunks, one zlib stream
        for k in range(0, len(data), split):
            out += chunk(b'IDAT', data[k:k + split])
    else:
        out += chunk(b'IDAT', data)
    return out + chunk(b'IEND', b'')

def write(name, data):
    with open(os.path.join(here, name), 'wb') as f:
        f.write(data)

# Every colour type and depth, plain and Adam7, 13 x 11 (odd: Adam7's
# passes partly empty).
W, H = 13, 11
for ctype, depths in [(0, [1, 2, 4, 8, 16]), (2, [8, 16]), (3, [1, 2, 4, 8]),
                      (4, [8, 16]), (6, [8, 16])]:
    for depth in depths:
        npal = min(1 << depth, 200) if ctype == 3 else 0
        for interlace in (0, 1):
            write('c%d-d%d-i%d.png' % (ctype, depth, interlace),
                  png(W, H, ctype, depth, interlace, npal))
# Tiny Adam7 images (passes empty), stored blocks, IDAT split in pieces.
write('tiny-1x1-i1.png', png(1, 1, 2, 8, 1))
write('tiny-3x2-i1.png', png(3, 2, 6, 16, 1))
write('stored.png', png(W, H, 2, 8, 0, level=0))
write('split.png', png(W, H, 2, 8, 0, split=7))

# PNM and PFM of the same pattern.
def pnm(magic, w, h, spp, maxval, ascii):
    head = b'%s\n# made by tools/mkpng.py\n%d %d\n%d\n' % (magic, w, h, maxval)
    vals = [sample(x, y, c, maxval) for y in range(h) for x in range(w) for c in range(spp)]
    if ascii:
        return head + b' '.join(b'%d' % v for v in vals) + b'\n'
    if maxval > 255:
        return head + b''.join(struct.pack('>H', v) for v in vals)
    return head + bytes(vals)
write('p2.pgm', pnm(b'P2', W, H, 1, 255, True))
write('p3.ppm', pnm(b'P3', W, H, 3, 1000, True))
write('p5.pgm', pnm(b'P5', W, H, 1, 255, False))
write('p6.ppm', pnm(b'P6', W, H, 3, 255, False))
write('p6-16.ppm', pnm(b'P6', W, H, 3, 65535, False))
def pfm(w, h, spp, little):
    head = b'%s\n%d %d\n%s\n' % (b'PF' if spp == 3 else b'Pf', w, h, b'-1.0' if little else b'1.0')
    fmt = '<f' if little else '>f'
    rows = [b''.join(struct.pack(fmt, sample(x, y, c, 255) / 255.0)
                     for x in range(w) for c in range(spp)) for y in range(h)]
    return head + b''.join(reversed(rows))  # bottom row first
write('rgb.pfm', pfm(W, H, 3, True))
write('grey-be.pfm', pfm(W, H, 1, False))

# Textures for the tests' scenes: a constant 0.5 (PFM, exact in binary),
# and a 16 x 16 checker of 4 x 4 squares, 8-bit grey, codes 255 and 0.
write('half.pfm', b'PF\n2 2\n-1.0\n' + struct.pack('<12f', *([0.5] * 12)))
checker = [[255 if ((x // 4) + (y // 4)) % 2 == 0 else 0 for x in range(16)] for y in range(16)]
raw = b''.join(b'\0' + bytes(r) for r in checker)
write('checker.png', b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', 16, 16, 8, 0, 0, 0, 0)) +
      chunk(b'IDAT', zlib.compress(raw, 9)) + chunk(b'IEND', b''))

# Hostile files.
good = png(W, H, 2, 8)
def bad(name, data):
    write('bad-' + name + '.png', data)
bad('signature', b'\x89PNG\r\n\x1a\x0b' + good[8:])
bad('truncated', good[:len(good) // 2])
bad('crc', good[:40] + bytes([good[40] ^ 1]) + good[41:])
ihdr_at = 8
big = struct.pack('>IIBBBBB', 1000000000, 1, 8, 2, 0, 0, 0)
bad('huge', good[:8] + chunk(b'IHDR', big) + good[8 + 25:])
bad('length', good[:8 + 25] + struct.pack('>I', 0x7ffffff0) + good[8 + 29:])
bad('depth', good[:8] + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 3, 2, 0, 0, 0)) + good[8 + 25:])
bad('no-iend', good[:-12])
bad('critical', good[:-12] + chunk(b'ZZZZ', b'x') + good[-12:])
bad('no-plte', b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 8, 3, 0, 0, 0)) +
    chunk(b'IDAT', zlib.compress(b'\0' * (W + 1) * H)) + chunk(b'IEND', b''))
bad('palette-index', b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 8, 3, 0, 0, 0)) +
    chunk(b'PLTE', bytes(12)) + chunk(b'IDAT', zlib.compress(b'\0' + bytes([9] * W) + (b'\0' * (W + 1)) * (H - 1))) +
    chunk(b'IEND', b''))
bad('filter', b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 8, 0, 0, 0, 0)) +
    chunk(b'IDAT', zlib.compress(b'\x07' + b'\0' * W + (b'\0' * (W + 1)) * (H - 1))) + chunk(b'IEND', b''))
bad('short-data', b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 8, 0, 0, 0, 0)) +
    chunk(b'IDAT', zlib.compress(b'\0' * (W + 1) * (H - 1))) + chunk(b'IEND', b''))
# A zip bomb: a 4 x 4 image whose stream inflates to 64 MiB.
bad('bomb', b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', 4, 4, 8, 0, 0, 0, 0)) +
    chunk(b'IDAT', zlib.compress(b'\0' * (64 << 20), 9)) + chunk(b'IEND', b''))
stream = zlib.compress(scanlines(W, H, 2, 8, 0, 0), 9)
bad('adler', b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 8, 2, 0, 0, 0)) +
    chunk(b'IDAT', stream[:-1] + bytes([stream[-1] ^ 1])) + chunk(b'IEND', b''))
