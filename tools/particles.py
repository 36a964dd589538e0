#!/usr/bin/env python3
"""Reads a particle cloud written by `qmcrad --particles FILE` (docs/FORMATS.md, "The
particle cloud") with the Python standard library alone.

    python3 tools/particles.py FILE              the header and the first records
    python3 tools/particles.py FILE --check T    sums the power per triangle and
                                                 compares it with the table T's phi
                                                 (unsubdivided): exit 0 if every
                                                 triangle agrees to the fixed-point
                                                 unit per deposit

As a module: header, records = read(path); each record a tuple
(x, y, z, dx, dy, dz, r, g, b, path, triangle, reflection, last)."""
import struct, sys

RECORD = struct.Struct('<3d3f3dQiHBx')  # 76 bytes, little-endian

def read(path):
    data = open(path, 'rb').read()
    end = data.index(b'\nend\n') + 5
    header = {}
    for line in data[:end].decode('ascii').splitlines()[1:-1]:
        key, _, value = line.partition(': ')
        header[key] = value
    if not data.startswith(b'qmcrad particles v1\n'):
        raise ValueError('%s: not a qmcrad particle cloud (v1)' % path)
    count = int(header['particles'])
    if len(data) - end != count * RECORD.size:
        raise ValueError('%s: %d bytes of records, %d expected' %
                         (path, len(data) - end, count * RECORD.size))
    return header, RECORD.iter_unpack(data[end:])

def check(cloud, table):
    header, records = read(cloud)
    sums, count = {}, {}
    for rec in records:
        t = rec[10]
        s = sums.setdefault(t, [0.0, 0.0, 0.0])
        for c in range(3):
            s[c] += rec[6 + c]
        count[t] = count.get(t, 0) + 1
    unit, worst, bad = None, 0.0, 0
    for line in open(table):
        if line.startswith('# power_unit:'):
            unit = float(line.split()[2])
        if line.startswith('#'):
            continue
        f = line.split()
        tri, phi = int(f[1]), [float(x) for x in f[9:12]]
        got = sums.get(tri, [0.0, 0.0, 0.0])
        for c in range(3):
            # Each deposit is rounded to the unit in the table; %.9g rounds phi.
            tol = count.get(tri, 0) * unit * 0.5 + abs(phi[c]) * 1e-8 + 1e-300
            worst = max(worst, abs(got[c] - phi[c]) / tol)
            bad += abs(got[c] - phi[c]) > tol
    print('%s: %s particles over %d triangles; worst |sum - phi| %.3f of the '
          'tolerance; %d beyond' % (cloud, header['particles'], len(sums), worst, bad))
    return bad == 0

if __name__ == '__main__':
    if len(sys.argv) == 4 and sys.argv[2] == '--check':
        sys.exit(0 if check(sys.argv[1], sys.argv[3]) else 1)
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    header, records = read(sys.argv[1])
    for k, v in header.items():
        print('%s: %s' % (k, v))
    for n, rec in enumerate(records):
        if n == 5:
            break
        print(rec)
