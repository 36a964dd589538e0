#!/usr/bin/env python3
"""Writes scenes/cornell-checker.obj, its MTL and scenes/checker.png: the
Cornell box of scenes/cornell.obj with a checkered floor, the textured scene
of the README; and scenes/cornell-specular.obj and its MTL: the box with
glossy blocks (Ks 0.25, Ns 30) and a mirror floor (illum 3, Ks 0.6), the
specular scene of the README. The PNG is made with Python's zlib and struct: 8 x 8 squares
of 32 texels, 8-bit sRGB codes of the linear reflectances 0.75 (cream) and
0.12 (slate blue). Run from the repository root:
python3 tools/mktextured.py"""
import os, struct, zlib

def srgb8(x):
    s = 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055
    return int(255 * s + 0.5)

light = [srgb8(c) for c in (0.75, 0.72, 0.62)]
dark = [srgb8(c) for c in (0.10, 0.12, 0.18)]
N, SQ = 256, 32
rows = b''
for y in range(N):
    row = bytearray([0])
    for x in range(N):
        row += bytes(light if (x // SQ + y // SQ) % 2 == 0 else dark)
    rows += bytes(row)

def chunk(kind, data):
    return struct.pack('>I', len(data)) + kind + data + \
        struct.pack('>I', zlib.crc32(kind + data) & 0xffffffff)

png = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', N, N, 8, 2, 0, 0, 0)) + \
    chunk(b'IDAT', zlib.compress(rows, 9)) + chunk(b'IEND', b'')
open('scenes/checker.png', 'wb').write(png)

def variant(name, header, change):
    """scenes/NAME.obj from scenes/cornell.obj: its header and mtllib
    replaced, every other line through change(line, group), which returns
    the lines to write in its place."""
    out, group = [], None
    for line in open('scenes/cornell.obj'):
        line = line.rstrip('\n')
        if line.startswith('# cornell:'):
            out.append('# %s: %s (tools/mktextured.py)' % (name, header))
            continue
        if line.startswith('mtllib'):
            out.append('mtllib %s.mtl' % name)
            continue
        if line.startswith('g '):
            group = line[2:]
        out.extend(change(line, group))
    open('scenes/%s.obj' % name, 'w').write('\n'.join(out) + '\n')

# The box with a vt per vertex (u = x / 556, v = z / 559.2: the floor's
# extent, so the floor holds the whole texture once) and floor corners
# v/vt; the floor's material is Kd 1 times the texture.
def checker_floor(line, group):
    if line.startswith('v '):
        x, y, z = map(float, line.split()[1:])
        return [line, 'vt %.7g %.7g' % (x / 556.0, z / 559.2)]
    if group == 'floor' and line == 'usemtl white':
        return ['usemtl floor']
    if group == 'floor' and line.startswith('f '):
        return ['f ' + ' '.join('%s/%s' % (i, i) for i in line.split()[1:])]
    return [line]
variant('cornell-checker', 'the Cornell box of cornell.obj, its floor textured',
        checker_floor)
mtl = open('scenes/cornell.mtl').read()
mtl += '\nnewmtl floor\nKd 1 1 1\nKe 0 0 0\nmap_Kd checker.png\n'
open('scenes/cornell-checker.mtl', 'w').write(mtl)

# The specular box: the blocks glossy, the floor a mirror.
def glossy_and_mirror(line, group):
    if line == 'usemtl white' and group == 'floor':
        return ['usemtl mirror']
    if line == 'usemtl white' and group in ('short_block', 'tall_block'):
        return ['usemtl glossy']
    return [line]
variant('cornell-specular', 'the Cornell box of cornell.obj, glossy blocks and a '
        'mirror floor', glossy_and_mirror)
open('scenes/cornell-specular.mtl', 'w').write(open('scenes/cornell.mtl').read() +
    '\nnewmtl glossy\nKd 0.5 0.49 0.47\nKs 0.25 0.25 0.25\nNs 30\nillum 2\n'
    '\nnewmtl mirror\nKd 0.2 0.2 0.2\nKs 0.6 0.6 0.6\nillum 3\n')
