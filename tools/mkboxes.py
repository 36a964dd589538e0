#!/usr/bin/env python3
"""mkboxes.py - writes scenes/box-plus-z.obj, scenes/box-minus-z.obj and
scenes/box-spheres.obj (with scenes/box.mtl): a Cornell box laid out as the boxes of public
archives are (McGuire's Computer Graphics Archive, exported by 3ds Max):
y up, 2 units wide, deep and high, every wall, the floor, the ceiling and
each block face two triangles, the lamp a small quad just under the
ceiling, the faces wound so that their fronts face into the room. One
opens toward +z (as scenes authored for OpenGL do), the other toward -z
(as scenes/cornell.obj does); they are mirror images in z. box-spheres
opens toward +z with a mirror and a dark glass-like sphere where the
blocks were (as McGuire's CornellBox-Sphere has them). Written by
qmcrad's authors from the layout alone: the tests of the default camera
and of the automatic display mesh, and the gallery of docs/, use them.

    python3 tools/mkboxes.py        # from the repository's root
"""
import os

def quad(a, b, c, d):
    return [(a, b, c), (a, c, d)]

def room(sign):
    """Faces (material, [triangles]) of the box open toward sign * z."""
    z0, z1 = -sign, sign          # back wall at z0, the opening at z1
    def P(x, y, z):
        return (x, y, z * 1.0)
    faces = []
    # Each quad is given counter-clockwise as seen from inside the room.
    def q(mat, pts):
        a, b, c, d = pts
        if sign < 0:               # the mirror image: winding reversed
            a, b, c, d = a, d, c, b
        faces.append((mat, quad(a, b, c, d)))
    # For the box open toward +z (back wall at z = -1):
    q('floor',   [P(-1, 0, z1 * 1), P(1, 0, z1 * 1), P(1, 0, z0), P(-1, 0, z0)])
    q('ceiling', [P(-1, 2, z0), P(1, 2, z0), P(1, 2, z1), P(-1, 2, z1)])
    q('back',    [P(-1, 0, z0), P(1, 0, z0), P(1, 2, z0), P(-1, 2, z0)])
    q('left',    [P(-1, 0, z1), P(-1, 0, z0), P(-1, 2, z0), P(-1, 2, z1)])
    q('right',   [P(1, 0, z0), P(1, 0, z1), P(1, 2, z1), P(1, 2, z0)])
    q('light',   [P(-0.24, 1.98, -0.22 * sign), P(0.23, 1.98, -0.22 * sign),
                  P(0.23, 1.98, 0.16 * sign), P(-0.24, 1.98, 0.16 * sign)])
    # Two blocks, their faces outward (into the room's air).
    def block(cx, cz, w, h, turn, mat):
        import math
        c, s = math.cos(turn), math.sin(turn)
        def corner(dx, y, dz):
            return P(cx + c * dx - s * dz, y, (cz + s * dx + c * dz) * -sign)
        v = [[corner(dx, y, dz) for dx, dz in ((-w, -w), (w, -w), (w, w), (-w, w))]
             for y in (0, h)]
        lo, hi = v
        tri = []
        tri += quad(hi[0], hi[3], hi[2], hi[1])          # top, facing up
        for k in range(4):                                # sides, facing out
            a, b = lo[k], lo[(k + 1) % 4]
            tri += quad(a, hi[k], hi[(k + 1) % 4], b)
        if sign < 0:
            tri = [(t[0], t[2], t[1]) for t in tri]
        # Outward from the block's centre: flip any face that points in.
        out = []
        for t in tri:
            e1 = [t[1][i] - t[0][i] for i in range(3)]
            e2 = [t[2][i] - t[0][i] for i in range(3)]
            n = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                 e1[0] * e2[1] - e1[1] * e2[0])
            m = [sum(p[i] for p in t) / 3 for i in range(3)]
            ctr = (cx, h / 2, cz * -sign)
            if sum(n[i] * (m[i] - ctr[i]) for i in range(3)) < 0:
                t = (t[0], t[2], t[1])
            out.append(t)
        faces.append((mat, out))
    block(0.33, 0.29, 0.3, 0.6, 0.29, 'short')
    block(-0.34, -0.28, 0.3, 1.2, -0.3, 'tall')
    return faces

def sphere(cx, cy, cz, r, mat, level=3):
    """An icosphere of 20 * 4^level triangles, fronts outward."""
    import math
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
         (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    def norm(p):
        l = math.sqrt(sum(c * c for c in p))
        return tuple(c / l for c in p)
    tris = [tuple(norm(v[i]) for i in t_) for t_ in f]
    for _ in range(level):
        out = []
        for a, b, c in tris:
            ab = norm([(a[i] + b[i]) / 2 for i in range(3)])
            bc = norm([(b[i] + c[i]) / 2 for i in range(3)])
            ca = norm([(c[i] + a[i]) / 2 for i in range(3)])
            out += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        tris = out
    return (mat, [tuple((cx + r * p[0], cy + r * p[1], cz + r * p[2]) for p in t_)
                  for t_ in tris])

def write(path, sign, spheres=False):
    faces = room(sign)
    if spheres:
        # McGuire's CornellBox-Sphere has a mirror and a glass sphere where
        # the blocks are: both dark in the diffuse picture.
        faces = [f for f in faces if f[0] not in ('short', 'tall')]
        faces.append(sphere(-0.42, 0.33, -0.28 * sign, 0.33, 'mirror'))
        faces.append(sphere(0.45, 0.33, 0.37 * sign, 0.33, 'glass'))
    verts, out = {}, []
    lines = ['# %s: written by tools/mkboxes.py; a Cornell box open toward %sz,'
             % (os.path.basename(path), '+' if sign > 0 else '-'),
             '# laid out as the boxes of public archives are (y up, two triangles',
             '# a face).', 'mtllib box.mtl']
    body = []
    for mat, tris in faces:
        body.append('usemtl %s' % mat)
        for t in tris:
            idx = []
            for p in t:
                key = tuple(round(c, 6) + 0.0 for c in p)
                if key not in verts:
                    verts[key] = len(verts) + 1
                    lines.append('v %.6g %.6g %.6g' % key)
                idx.append(verts[key])
            body.append('f %d %d %d' % tuple(idx))
    with open(path, 'w') as f:
        f.write('\n'.join(lines + body) + '\n')

MTL = """# box.mtl: the materials of tools/mkboxes.py's boxes
newmtl floor
Kd 0.725 0.71 0.68
newmtl ceiling
Kd 0.725 0.71 0.68
newmtl back
Kd 0.725 0.71 0.68
newmtl left
Kd 0.63 0.065 0.05
newmtl right
Kd 0.14 0.45 0.091
newmtl short
Kd 0.725 0.71 0.68
newmtl tall
Kd 0.725 0.71 0.68
newmtl light
Kd 0.78 0.78 0.78
Ke 17 12 4
newmtl mirror
Kd 0.01 0.01 0.01
Ks 0.95 0.95 0.95
illum 3
newmtl glass
Kd 0.02 0.02 0.02
Ks 0.05 0.05 0.05
Ns 500
"""

if __name__ == '__main__':
    write('scenes/box-plus-z.obj', 1)
    write('scenes/box-minus-z.obj', -1)
    write('scenes/box-spheres.obj', 1, spheres=True)
    with open('scenes/box.mtl', 'w') as f:
        f.write(MTL)
