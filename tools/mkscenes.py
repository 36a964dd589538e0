#!/usr/bin/env python3
"""Writes the test scenes of scenes/: squares.obj (two parallel unit squares,
the form-factor test) and furnace.obj (a room with a pillar, the closed
furnace). Run from the repository root: python3 tools/mkscenes.py"""

def quad_cells(o, u, v, nu, nv, skip=lambda i, j: False):
    """Cells of the parallelogram o + s u + t v, front face along u x v."""
    for i in range(nu):
        for j in range(nv):
            if skip(i, j):
                continue
            p = lambda a, b: tuple(o[k] + a / nu * u[k] + b / nv * v[k] for k in range(3))
            p00, p10, p11, p01 = p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)
            yield (p00, p10, p11)
            yield (p00, p11, p01)

def write(path, header, mtllib, groups):
    verts, index, lines = [], {}, []
    for mat, tris in groups:
        lines.append("usemtl %s" % mat)
        for t in tris:
            ids = []
            for p in t:
                key = tuple(round(c, 9) for c in p)
                if key not in index:
                    index[key] = len(verts) + 1
                    verts.append(key)
                ids.append(index[key])
            lines.append("f %d %d %d" % tuple(ids))
    with open(path, "w") as f:
        f.write(header + "mtllib %s\n" % mtllib)
        for v in verts:
            f.write("v %.9g %.9g %.9g\n" % v)
        f.write("\n".join(lines) + "\n")

X, Y, Z = (1, 0, 0), (0, 1, 0), (0, 0, 1)
def s(v, k): return tuple(k * c for c in v)

# Two unit squares at distance 1: the emitter faces +z, the receiver -z.
write("scenes/squares.obj",
      "# squares: emitting unit square at z = 0 facing +z, black unit square\n"
      "# at z = 1 facing it. Power on the receiver = pi * F, F = 0.19982.\n",
      "squares.mtl",
      [("emitter", list(quad_cells((0, 0, 0), X, Y, 1, 1))),
       ("receiver", list(quad_cells((0, 0, 1), Y, X, 1, 1)))])
with open("scenes/squares.mtl", "w") as f:
    f.write("newmtl emitter\nKd 0 0 0\nKe 1 1 1\n\nnewmtl receiver\nKd 0 0 0\nKe 0 0 0\n")

# A 5 x 3 x 5 room with a 1 x 3 x 1 pillar in the middle, 1 x 1 cells.
pillar = lambda i, j: (i, j) == (2, 2)
room = []
room += quad_cells((0, 0, 0), s(Z, 5), s(X, 5), 5, 5, pillar)    # floor, +y
room += quad_cells((0, 3, 0), s(X, 5), s(Z, 5), 5, 5, pillar)    # ceiling, -y
room += quad_cells((0, 0, 0), s(Y, 3), s(Z, 5), 3, 5)            # x = 0, +x
room += quad_cells((5, 0, 0), s(Z, 5), s(Y, 3), 5, 3)            # x = 5, -x
room += quad_cells((0, 0, 0), s(X, 5), s(Y, 3), 5, 3)            # z = 0, +z
room += quad_cells((0, 0, 5), s(Y, 3), s(X, 5), 3, 5)            # z = 5, -z
room += quad_cells((2, 0, 2), s(Z, 1), s(Y, 3), 1, 3)            # pillar -x
room += quad_cells((3, 0, 2), s(Y, 3), s(Z, 1), 3, 1)            # pillar +x
room += quad_cells((2, 0, 2), s(Y, 3), s(X, 1), 3, 1)            # pillar -z
room += quad_cells((2, 0, 3), s(X, 1), s(Y, 3), 1, 3)            # pillar +z
write("scenes/furnace.obj",
      "# furnace: a closed 5 x 3 x 5 room with a 1 x 3 x 1 pillar (not convex),\n"
      "# 1 x 1 cells, 240 triangles. Every surface Ke = 1, Kd = 0.5: L = 2.\n",
      "furnace.mtl", [("glow", room)])
with open("scenes/furnace.mtl", "w") as f:
    f.write("newmtl glow\nKd 0.5 0.5 0.5\nKe 1 1 1\n")
