#!/usr/bin/python3
"""tools/mkatrium.py - scenes/atrium.obj: a hall lit from outside only, by
the sky and the sun through three tall windows in its east wall (+x) and a
skylight in its roof, with a stone floor (and a terrace outside the
windows) textured by a JPEG (atrium-stone.jpg, written here by PIL). Every
wall, the floor and the roof are solid slabs 0.3 thick, so that no face is
lit from both sides (qmcrad's elements are two-sided); each box face is cut into cells of at most 0.75 units. The hall
is 12 x 5 x 10 units (x east, y up, z north). Run from the repository root
with Debian's /usr/bin/python3 (python3-pil); the files are checked in."""
import math
import random

from PIL import Image

CELL = 0.75
verts, vts, faces, index = [], [], [], {}


def vertex(p):
    key = tuple(round(c, 6) for c in p)
    if key not in index:
        index[key] = len(verts) + 1
        verts.append(key)
    return index[key]


def face_cells(o, u, v, mat, uv=None):
    """The rectangle o + s u + t v (s, t in [0, 1]) cut into cells, front
    along u x v; uv(p) gives a point's texture coordinates, if any."""
    lu, lv = math.dist((0, 0, 0), u), math.dist((0, 0, 0), v)
    nu, nv = max(1, math.ceil(lu / CELL - 1e-9)), max(1, math.ceil(lv / CELL - 1e-9))
    for i in range(nu):
        for j in range(nv):
            def p(a, b):
                return tuple(o[k] + a / nu * u[k] + b / nv * v[k] for k in range(3))
            q = [p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]
            ids = [vertex(x) for x in q]
            t = []
            if uv:
                for x in q:
                    vts.append(uv(x))
                    t.append(len(vts))
            faces.append((mat, ids, t))


def box(lo, hi, mat, top=None):
    """A solid box, its six faces outward; top: the material of its top
    face, textured in x and z, if given."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    dx, dy, dz = (x1 - x0, 0, 0), (0, y1 - y0, 0), (0, 0, z1 - z0)
    face_cells((x0, y0, z0), dy, dx, mat)            # -z
    face_cells((x0, y0, z1), dx, dy, mat)            # +z
    face_cells((x0, y0, z0), dz, dy, mat)            # -x
    face_cells((x1, y0, z0), dy, dz, mat)            # +x
    face_cells((x0, y0, z0), dx, dz, mat)            # -y
    if top:
        face_cells((x0, y1, z0), dz, dx, top[0], top[1])  # +y
    else:
        face_cells((x0, y1, z0), dz, dx, mat)


T = 0.3  # wall thickness
W, H, D = 12.0, 5.0, 10.0
# The floor, reaching out past the east wall as a terrace (what the windows
# show below the horizon, and sunlight sent in again), its top the stone
# texture: one tile of the image every 2 units.
box((-T, -T, -T), (W + 4, 0, D + T), "slab", ("stone", lambda p: (p[0] / 2, p[2] / 2)))
# The roof, with a skylight x 4 .. 8, z 4 .. 6.
for lo, hi in [((-T, H, -T), (W + T, H + T, 4)), ((-T, H, 6), (W + T, H + T, D + T)),
               ((-T, H, 4), (4, H + T, 6)), ((8, H, 4), (W + T, H + T, 6))]:
    box(lo, hi, "plaster")
box((-T, 0, D), (W + T, H, D + T), "plaster")          # north wall
box((-T, 0, -T), (W + T, H, 0), "plaster")             # south wall
box((-T, 0, 0), (0, H, D), "ochre")                    # west wall
# The east wall: three windows, y 1 .. 4, z 1.5 .. 3, 4.25 .. 5.75, 7 .. 8.5.
box((W, 0, 0), (W + T, 1, D), "plaster")
box((W, 4, 0), (W + T, H, D), "plaster")
for z0, z1 in [(0, 1.5), (3, 4.25), (5.75, 7), (8.5, D)]:
    box((W, 1, z0), (W + T, 4, z1), "plaster")
# Two columns under the skylight's edge, and a long bench.
for z in (3.0, 7.0):
    box((5.75, 0, z - 0.25), (6.25, H, z + 0.25), "column")
box((2.0, 0, 4.4), (4.5, 0.45, 5.6), "wood")

with open("scenes/atrium.mtl", "w") as f:
    f.write("# tools/mkatrium.py: lit from outside only (--sky, --sun)\n"
            "newmtl plaster\nKd 0.72 0.70 0.66\n"
            "newmtl ochre\nKd 0.75 0.55 0.30\n"
            "newmtl column\nKd 0.62 0.60 0.56\n"
            "newmtl wood\nKd 0.45 0.30 0.18\n"
            "newmtl slab\nKd 0.40 0.37 0.33\n"
            "newmtl stone\nKd 1 1 1\nmap_Kd atrium-stone.jpg\n")
with open("scenes/atrium.obj", "w") as f:
    f.write("# tools/mkatrium.py: a hall lit through its windows and skylight;\n"
            "# qmcrad --sky 0.5,0.6,0.8 --sun 1,1.1,0.35 --sun-irradiance 9,8.5,7.5 ...\n"
            "mtllib atrium.mtl\n")
    for v in verts:
        f.write("v %.6g %.6g %.6g\n" % v)
    for t in vts:
        f.write("vt %.6g %.6g\n" % t)
    mat = None
    for m, ids, t in faces:
        if m != mat:
            f.write("usemtl %s\n" % m)
            mat = m
        if t:
            f.write("f %d/%d %d/%d %d/%d\n" % (ids[0], t[0], ids[1], t[1], ids[2], t[2]))
            f.write("f %d/%d %d/%d %d/%d\n" % (ids[0], t[0], ids[2], t[2], ids[3], t[3]))
        else:
            f.write("f %d %d %d\nf %d %d %d\n" % (ids[0], ids[1], ids[2], ids[0], ids[2], ids[3]))

# The stone: 2 x 2 flagstones a tile, grey-beige with grain, dark joints.
random.seed(7)
N = 256
img = Image.new("RGB", (N, N))
px = img.load()
tone = {(i, j): random.uniform(0.75, 1.05) for i in range(2) for j in range(2)}
for y in range(N):
    for x in range(N):
        i, j = x * 2 // N, y * 2 // N
        edge = min(x % (N // 2), y % (N // 2), N // 2 - 1 - x % (N // 2), N // 2 - 1 - y % (N // 2))
        g = tone[(i, j)] * (0.85 + 0.15 * math.sin(x * 0.21 + 3 * math.sin(y * 0.05))) \
            + random.uniform(-0.06, 0.06)
        if edge < 3:
            g *= 0.45
        px[x, y] = tuple(max(0, min(255, int(255 * g * c))) for c in (0.62, 0.58, 0.52))
img.save("scenes/atrium-stone.jpg", "JPEG", quality=85, subsampling=2, progressive=True)
print("%d vertices, %d triangles" % (len(verts), 2 * len(faces)))
