#!/usr/bin/env python3
"""The beam method's caustic against Mitsuba 3's particle tracer, at equal error (issue 18), measured by hand.

A glass icosphere of this script's own tessellation (radius 0.4, 5,120 triangles, vertex normals on the sphere,
n = 1.5 with Fresnel) focuses a point light onto a diffuse floor; both renderers read the same OBJ files. The
conversion: tilefarm's diffuse term is `kd E`, Mitsuba's `reflectance / pi E`, so the floor's reflectance is
`pi kd`; the point light's intensity is the same radiant intensity in both (tilefarm with inverse-square
falloff); the glass is Mitsuba's `dielectric` with the same index; Mitsuba's film has a box filter, as
tilefarm's grid of samples is a box. Pixels that see the ball are left out of the error (a Whitted ball is not
a path-traced one), so what is compared is the floor: direct light, the shadow and the caustic in it.

The error is the issue's: the median over 8 x 8 blocks of |mean(test) - mean(reference)| / mean(reference).
A check comes first: with the ball taken out the floor is direct light alone, which tilefarm computes exactly,
so `farm render` must agree with Mitsuba's `direct` integrator there to 0.5% (the conversion is right).

Usage: python3 -m venv .mitsuba && .mitsuba/bin/pip install mitsuba numpy
       .mitsuba/bin/python bench/caustic_reference.py [--reference-spp N] [--out DIR]
It needs `target/release/farm` (cargo build --release --bin farm, or `--farm PATH`) and prints one JSON object
per measurement. `--check-only` runs the conversion check alone (CI does, with the debug binary).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

SIZE = 96
KD = 0.25
INTENSITY = 4.0
LIGHT = (0.0, 2.0, -0.8)
EYE = (0.0, 1.4, 2.4)
LOOK_AT = (0.0, 0.0, 0.35)
FOV_Y = 30.0
CENTRE = (0.0, 0.6, 0.0)
RADIUS = 0.4


def icosphere(subdivisions):
    """The unit icosphere split `subdivisions` times: vertices and triangles wound outwards."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    vertices = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
                (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    vertices = [tuple(c / math.sqrt(sum(x * x for x in v)) for c in v) for v in vertices]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11),
             (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        midpoints = {}

        def middle(a, b):
            key = (min(a, b), max(a, b))
            if key not in midpoints:
                m = [(p + q) / 2.0 for p, q in zip(vertices[a], vertices[b])]
                n = math.sqrt(sum(x * x for x in m))
                vertices.append(tuple(x / n for x in m))
                midpoints[key] = len(vertices) - 1
            return midpoints[key]

        split = []
        for a, b, c in faces:
            ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
            split += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = split
    return vertices, faces


def write_meshes(directory):
    """sphere.obj (the ball, with its normals) and floor.obj (an 8 x 8 square at y = 0, facing up)."""
    vertices, faces = icosphere(4)
    lines = []
    for v in vertices:
        lines.append("v %.9f %.9f %.9f" % tuple(CENTRE[i] + RADIUS * v[i] for i in range(3)))
    for v in vertices:
        lines.append("vn %.9f %.9f %.9f" % v)
    for a, b, c in faces:
        lines.append("f %d//%d %d//%d %d//%d" % (a + 1, a + 1, b + 1, b + 1, c + 1, c + 1))
    (directory / "sphere.obj").write_text("\n".join(lines) + "\n")
    floor = ["v -4 0 -4", "v 4 0 -4", "v 4 0 4", "v -4 0 4", "vn 0 1 0",
             "f 1//1 3//1 2//1", "f 1//1 4//1 3//1"]
    (directory / "floor.obj").write_text("\n".join(floor) + "\n")
    return len(faces)


def scene_toml(directory, ball, quality, spp):
    """tilefarm's scene file: the floor, the ball unless `ball` is false, at caustic quality `quality`."""
    text = f"""[camera]
eye = {list(EYE)}
look_at = {list(LOOK_AT)}
fov_y = {FOV_Y}

[render]
width = {SIZE}
height = {SIZE}
spp = {spp}
max_depth = 7
ambient = 0
falloff = "inverse_square"
caustic_quality = {quality}

[[light]]
position = {list(LIGHT)}
intensity = {INTENSITY}

[material.floor]
kd = {KD}

[material.glass]
kd = 0
kr = 1
kt = 1
ior = 1.5
fresnel = true

[[mesh]]
obj = "floor.obj"
material = "floor"
"""
    if ball:
        text += '\n[[mesh]]\nobj = "sphere.obj"\nmaterial = "glass"\n'
    path = directory / f"scene-{'ball' if ball else 'floor'}-{quality}.toml"
    path.write_text(text)
    return path


def mitsuba_scene(mi, directory, ball, integrator, spp):
    """The same scene for Mitsuba 3."""
    scene = {
        "type": "scene",
        "integrator": integrator,
        "sensor": {
            "type": "perspective",
            "fov": FOV_Y,
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=EYE, target=LOOK_AT, up=(0, 1, 0)),
            "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp, "seed": 7},
        },
        "light": {"type": "point", "position": LIGHT, "intensity": {"type": "rgb", "value": INTENSITY}},
        "floor": {"type": "obj", "filename": str(directory / "floor.obj"),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": math.pi * KD}}},
    }
    if ball:
        scene["ball"] = {"type": "obj", "filename": str(directory / "sphere.obj"),
                         "bsdf": {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}}
    return scene


def render_mitsuba(mi, directory, ball, integrator, spp):
    """The image (height x width x 3, linear) and the render call's seconds."""
    scene = mi.load_dict(mitsuba_scene(mi, directory, ball, integrator, spp))
    started = time.perf_counter()
    image = mi.render(scene, spp=spp)
    seconds = time.perf_counter() - started
    return np.array(image)[:, :, :3], seconds


def render_farm(mi, farm, directory, ball, quality, spp):
    """tilefarm's image (EXR, linear) from the `farm` binary, the whole process's seconds and its statistics."""
    scene = scene_toml(directory, ball, quality, spp)
    out = directory / f"farm-{scene.stem}.exr"
    stats = directory / f"farm-{scene.stem}.json"
    started = time.perf_counter()
    subprocess.run([str(farm), "render", str(scene), "-o", str(out), "--threads", "2", "--stats-json", str(stats)],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    seconds = time.perf_counter() - started
    image = np.array(mi.Bitmap(str(out)))[:, :, :3]
    return image, seconds, json.loads(stats.read_text())


def floor_mask():
    """True where a pixel's whole footprint (its corners and centre) misses the ball, grown by 2%."""
    eye = np.array(EYE)
    forward = np.array(LOOK_AT) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.array([0.0, 1.0, 0.0]))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = math.tan(math.radians(FOV_Y) / 2.0)
    centre = np.array(CENTRE)
    mask = np.ones((SIZE, SIZE), dtype=bool)
    for dy, dx in [(0.0, 0.0), (0.5, 0.5), (-0.5, 0.5), (0.5, -0.5), (-0.5, -0.5)]:
        ys, xs = np.mgrid[0:SIZE, 0:SIZE]
        u = ((xs + 0.5 + dx) / SIZE * 2.0 - 1.0) * half
        v = (1.0 - (ys + 0.5 + dy) / SIZE * 2.0) * half
        d = forward[None, None, :] + u[..., None] * right + v[..., None] * up
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        oc = eye - centre
        b = np.sum(d * oc, axis=2)
        c = np.dot(oc, oc) - (RADIUS * 1.02) ** 2
        mask &= (b * b - c) < 0.0
    return mask


def block_error(test, reference, mask):
    """The median over 8 x 8 blocks wholly on the floor of the relative error of the blocks' mean luminance."""
    def luminance(image):
        return image @ np.array([0.2126, 0.7152, 0.0722])
    t, r = luminance(test), luminance(reference)
    errors = []
    for y in range(0, SIZE, 8):
        for x in range(0, SIZE, 8):
            if not mask[y:y + 8, x:x + 8].all():
                continue
            mean = r[y:y + 8, x:x + 8].mean()
            if mean > 0.0:
                errors.append(abs(t[y:y + 8, x:x + 8].mean() - mean) / mean)
    return float(np.median(errors)), len(errors)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference-spp", type=int, default=65536)
    parser.add_argument("--out", type=Path, default=ROOT / "bench-out" / "caustic-reference")
    parser.add_argument("--levels", default="1,2,3,4,5,6")
    parser.add_argument("--ptracer-spp", default="64,256,1024,4096")
    parser.add_argument("--farm", type=Path, default=ROOT / "target" / "release" / "farm", help="the farm binary")
    parser.add_argument("--check-only", action="store_true",
                        help="only the conversion check (direct light against Mitsuba's direct integrator): CI runs it")
    args = parser.parse_args()
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    # The render progress bar would run into the JSON lines on stdout.
    mi.logger().clear_appenders()
    args.out.mkdir(parents=True, exist_ok=True)
    triangles = write_meshes(args.out)
    mask = floor_mask()
    everything = np.ones((SIZE, SIZE), dtype=bool)

    def say(record):
        print(json.dumps(record), flush=True)

    # The conversion, on direct light alone (no ball): tilefarm is exact there, Mitsuba's direct integrator
    # converges fast.
    farm_floor, _, _ = render_farm(mi, args.farm, args.out, False, '"medium"', 16)
    direct, direct_s = render_mitsuba(mi, args.out, False, {"type": "direct"}, 1024)
    error, blocks = block_error(farm_floor, direct, everything)
    say({"check": "direct light, no ball", "median_block_error": error, "blocks": blocks, "mitsuba_s": direct_s})
    if error > 0.005:
        sys.exit(f"the conversion is off: direct light differs from Mitsuba's by {100 * error:.2f}% (> 0.5%)")
    if args.check_only:
        return 0

    # Two references: max_depth 5 carries the light the beam method models (a light's specular chains ending on
    # one diffuse surface: a transmission through the ball, one internal reflection, the Fresnel reflection
    # off it); max_depth 7 adds what a Whitted renderer leaves out (light the lit floor sends back through the
    # ball, further internal reflections).
    references = {}
    for depth in (5, 7):
        path = args.out / f"reference-depth{depth}-{args.reference_spp}.npy"
        if path.exists():
            references[depth] = np.load(path)
            continue
        references[depth], seconds = render_mitsuba(mi, args.out, True, {"type": "ptracer", "max_depth": depth},
                                                    args.reference_spp)
        np.save(path, references[depth])
        say({"reference": "ptracer", "max_depth": depth, "spp": args.reference_spp, "seconds": seconds})
    # The reference's own noise: the ptracer's error below falls as 1 / sqrt(spp) against it, so the reference
    # (16 times the curve's last sample count) has about a quarter of the last point's error.
    say({"sphere_triangles": triangles, "floor_blocks": block_error(references[5], references[5], mask)[1],
         "depth 7 against depth 5": block_error(references[7], references[5], mask)[0]})

    for spp in [int(s) for s in args.ptracer_spp.split(",")]:
        image, seconds = render_mitsuba(mi, args.out, True, {"type": "ptracer", "max_depth": 5}, spp)
        say({"renderer": "mitsuba ptracer (max_depth 5)", "spp": spp, "seconds": seconds,
             "median_block_error": block_error(image, references[5], mask)[0]})
    for level in [int(s) for s in args.levels.split(",")]:
        image, seconds, stats = render_farm(mi, args.farm, args.out, True, level, 16)
        say({"renderer": "tilefarm beams", "level": level, "seconds": seconds,
             "median_block_error": block_error(image, references[5], mask)[0],
             "against depth 7": block_error(image, references[7], mask)[0],
             "caustic_pass_s": stats["caustic_pass_s"], "caustic_triangles": stats["caustic_triangles"],
             "lost_fraction": stats["caustic_lost_fraction"]})


if __name__ == "__main__":
    sys.exit(main())
