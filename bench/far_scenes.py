"""The files of the far-from-the-origin tables (issue 12): shared models moved by an offset written into their
OBJ (every `v` line in full f64, as Python's repr writes it), and the glass-ball scene of the issue (an icosphere
of radius 0.4 and 5,120 triangles, n = 1.5, focusing a point light onto a diffuse floor) at the origin, moved as a
whole, and standing 4e4 from the centre of a floor 1e5 wide. Everything goes to bench-out/far/; nothing is
random, so the files are the same on every run.
"""
import math
import os

from common import OUT, model

FAR = os.path.join(OUT, "far")


def moved_model(name, offset, tag, scale=1.0):
    """The shared model `name` with every vertex scaled by `scale`, then moved by `offset`, as
    bench-out/far/NAME@TAG.obj."""
    os.makedirs(FAR, exist_ok=True)
    path = os.path.join(FAR, f"{name}@{tag}.obj")
    if os.path.exists(path):
        return path
    lines = []
    with open(model(name), encoding="utf-8", errors="replace") as file:
        for line in file:
            words = line.split()
            if words and words[0] == "v":
                p = [float(words[i + 1]) * scale + offset[i] for i in range(3)]
                lines.append(f"v {p[0]!r} {p[1]!r} {p[2]!r}\n")
            else:
                lines.append(line)
    with open(path, "w") as file:
        file.writelines(lines)
    return path


def icosphere(subdivisions, radius, centre):
    """Vertices, unit normals and counter-clockwise faces of an icosphere (20 * 4^subdivisions triangles)."""
    t = (1 + math.sqrt(5)) / 2
    unit = lambda v: tuple(c / math.sqrt(sum(x * x for x in v)) for c in v)  # noqa: E731
    verts = [unit(v) for v in [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
                               (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
             (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        middle = {}

        def split(a, b):
            key = (min(a, b), max(a, b))
            if key not in middle:
                verts.append(unit(tuple((verts[a][i] + verts[b][i]) / 2 for i in range(3))))
                middle[key] = len(verts) - 1
            return middle[key]

        finer = []
        for a, b, c in faces:
            ab, bc, ca = split(a, b), split(b, c), split(c, a)
            finer += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = finer
    points = [tuple(centre[i] + v[i] * radius for i in range(3)) for v in verts]
    return points, verts, faces


def obj_text(points, normals, faces, offset):
    out = [f"v {p[0] + offset[0]!r} {p[1] + offset[1]!r} {p[2] + offset[2]!r}\n" for p in points]
    out += [f"vn {n[0]!r} {n[1]!r} {n[2]!r}\n" for n in normals]
    if normals:
        out += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}\n" for a, b, c in faces]
    else:
        out += [f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces]
    return "".join(out)


def floor_mesh(x0, x1, z0, z1):
    return [(x0, 0.0, z0), (x0, 0.0, z1), (x1, 0.0, z1), (x1, 0.0, z0)], [], [(0, 1, 2), (0, 2, 3)]


LIGHT = (0.9, 2.6, -0.7)
EYE = (0.3, 1.7, 2.4)
LOOK_AT = (-0.1, 0.2, -0.1)


def point(p, offset):
    return "[" + ", ".join(repr(p[i] + offset[i]) for i in range(3)) + "]"


def glass_ball_scene(tag, offset=(0.0, 0.0, 0.0), floor=(-4.0, 4.0, -4.0, 4.0)):
    """The glass-ball scene moved by `offset`, over the floor `(x0, x1, z0, z1)`: bench-out/far/TAG/scene.toml and
    scene-off.toml (the same with `caustics = "off"`, for the caustics' share of the image). Returns both paths."""
    folder = os.path.join(FAR, tag)
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "ball.obj"), "w") as file:
        file.write(obj_text(*icosphere(4, 0.4, (0.0, 0.4, 0.0)), offset))
    with open(os.path.join(folder, "floor.obj"), "w") as file:
        file.write(obj_text(*floor_mesh(*floor), offset))
    paths = []
    for name, caustics in [("scene.toml", "auto"), ("scene-off.toml", "off")]:
        toml = (f"# The glass ball of issue 12, moved by {offset}, floor x in [{floor[0]}, {floor[1]}], "
                f"z in [{floor[2]}, {floor[3]}].\n"
                f"[camera]\neye = {point(EYE, offset)}\nlook_at = {point(LOOK_AT, offset)}\nfov_y = 45\n\n"
                f"[render]\nwidth = 320\nheight = 240\nspp = 4\nmax_depth = 5\nambient = 0.1\n"
                f"caustics = \"{caustics}\"\n\n"
                f"[[light]]\nposition = {point(LIGHT, offset)}\nintensity = 1\n\n"
                "[material.glass]\nkd = 0\nks = 0.6\nns = 400\nkr = 1\nkt = 1\nior = 1.5\nfresnel = true\n\n"
                "[material.floor]\nkd = 0.75\n\n"
                "[[mesh]]\nobj = \"ball.obj\"\nmaterial = \"glass\"\n\n[[mesh]]\nobj = \"floor.obj\"\n"
                "material = \"floor\"\n")
        path = os.path.join(folder, name)
        with open(path, "w") as file:
            file.write(toml)
        paths.append(path)
    return paths
