#!/usr/bin/env python3
"""Writes an OBJ of thin solids spread over an 80 x 80 ground slab to stdout: 60 tables (tops
0.04 thick on 0.2-wide legs), 40 walls 0.05 thick and 2 high, 40 mats 0.06 thick, placed by a
seeded generator. Used in docs/cosine-estimator.md to measure how cascade levels draw thin solids:

    python3 scripts/plates-field.py > plates-field.obj
    slicemap-ao render --scene plates-field.obj --radius 0.5 --eye 0,6,30 --target 0,0,0 \\
        --size 256x256 --score --levels 3 --grid-budget-mib 8
"""
import random

FACES = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


def box(lines, first, name, lo, hi):
    """Appends a closed box (faces wound counter-clockwise seen from outside)."""
    lines.append(f"o {name}")
    for x in (lo[0], hi[0]):
        for y in (lo[1], hi[1]):
            for z in (lo[2], hi[2]):
                lines.append(f"v {x:.4f} {y:.4f} {z:.4f}")
    for f in FACES:
        lines.append("f " + " ".join(str(first + i + 1) for i in f))
    return first + 8


def main():
    rng = random.Random(7)
    lines, n = [], 0
    n = box(lines, n, "ground", (-40, -1, -40), (40, 0, 40))
    for i in range(60):
        x, z = rng.uniform(-35, 35), rng.uniform(-35, 35)
        h, s = rng.uniform(0.3, 1.2), rng.uniform(0.8, 2.5)
        n = box(lines, n, f"table{i}", (x, h, z), (x + s, h + 0.04, z + s))
        c = (x + s / 2, z + s / 2)
        n = box(lines, n, f"leg{i}", (c[0] - 0.1, 0, c[1] - 0.1), (c[0] + 0.1, h, c[1] + 0.1))
    for i in range(40):
        x, z, length = rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(1, 4)
        hi = (x + length, 2, z + 0.05) if i % 2 else (x + 0.05, 2, z + length)
        n = box(lines, n, f"wall{i}", (x, 0, z), hi)
    for i in range(40):
        x, z, s = rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(2, 5)
        n = box(lines, n, f"mat{i}", (x, 0, z), (x + s, 0.06, z + s))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
