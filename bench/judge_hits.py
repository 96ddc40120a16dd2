#!/usr/bin/env python3
"""Which of two hit files is right where they name different triangles: the exact answer, in f64.

    .peers/bin/python bench/judge_hits.py MESH.obj IN.rays A.hits B.hits

Reads the mesh as raykit does, rounds its vertices to f32 (what both tracers were given), and for every ray whose
hits name different triangles recomputes in f64 each named triangle's plane crossing and whether it lies inside
the triangle. A side is right on a ray when its triangle is hit (inside, ahead) and no nearer than the other's
exact hit, or when it reports a miss and no triangle of the mesh is hit in f64 at all. Prints one JSON line:
rays, differing, right_a, right_b, neither.
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "peers"))
import raykit  # noqa: E402


def read_hits(path):
    hits = np.fromfile(path, dtype=np.dtype([("i", "<i4"), ("t", "<f4")]))
    return hits["i"]


def exact(vertices, faces, ray, triangle):
    """The f64 distance to the triangle's plane along the ray if the crossing is ahead and inside, else None."""
    if triangle < 0:
        return None
    origin, direction = ray[:3], ray[3:]
    p0, p1, p2 = vertices[faces[triangle]]
    normal = np.cross(p1 - p0, p2 - p0)
    along = normal @ direction
    if along == 0:
        return None
    t = normal @ (p0 - origin) / along
    point = origin + t * direction
    sides = [np.cross(b - a, point - a) @ normal for a, b in ((p0, p1), (p1, p2), (p2, p0))]
    inside = all(s >= 0 for s in sides) or all(s <= 0 for s in sides)
    return t if inside and t > 0 else None


def hits_anything(vertices, faces, ray):
    """Whether any triangle is hit in f64 (ahead, inside, with area)."""
    p0, p1, p2 = (vertices[faces[:, i]] for i in range(3))
    normal = np.cross(p1 - p0, p2 - p0)
    origin, direction = ray[:3], ray[3:]
    with np.errstate(all="ignore"):
        t = np.einsum("ij,ij->i", normal, p0 - origin) / (normal @ direction)
        point = origin + t[:, None] * direction
        sides = [np.einsum("ij,ij->i", np.cross(b - a, point - a), normal) for a, b in ((p0, p1), (p1, p2), (p2, p0))]
    inside = ((sides[0] >= 0) & (sides[1] >= 0) & (sides[2] >= 0)) | ((sides[0] <= 0) & (sides[1] <= 0) & (sides[2] <= 0))
    return bool((inside & (t > 0) & np.isfinite(t)).any())


def main():
    mesh, rays, a, b = sys.argv[1:5]
    vertices, faces = raykit.load_mesh(mesh)
    vertices = vertices.astype(np.float32).astype(np.float64)
    rays = raykit.read_rays(rays).astype(np.float64)
    ia, ib = read_hits(a), read_hits(b)
    right_a = right_b = neither = 0
    differing = np.nonzero(ia != ib)[0]
    for k in differing:
        ta, tb = exact(vertices, faces, rays[k], ia[k]), exact(vertices, faces, rays[k], ib[k])
        if ta is not None and (tb is None or ta <= tb * (1 + 1e-9)):
            right_a += 1
        elif tb is not None and (ta is None or tb <= ta * (1 + 1e-9)):
            right_b += 1
        elif (ia[k] < 0 or ib[k] < 0) and not hits_anything(vertices, faces, rays[k]):
            right_a += int(ia[k] < 0)
            right_b += int(ib[k] < 0)
        else:
            neither += 1
    print(json.dumps({"rays": len(rays), "differing": len(differing), "right_a": right_a, "right_b": right_b,
                      "neither": neither}))


if __name__ == "__main__":
    main()
