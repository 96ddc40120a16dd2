#!/usr/bin/env python3
"""The beam method's caustic against Mitsuba 3's particle tracer, at equal error (issue 18): BENCHMARKS.md table 14.

Two scenes, each a specular object over a diffuse floor lit by one point light, both renderers reading the same
OBJ files of this script's own tessellation:
- `ball`: a glass icosphere (radius 0.4, 5,120 triangles, vertex normals on the sphere, n = 1.5 with Fresnel)
  focusing the light onto the floor;
- `mirror`: a concave half-cylinder mirror standing on the floor (radius 0.6, height 0.4, 2 x 64 x 4 triangles,
  its normals), the coffee cup's cardioid caustic.
The conversion: tilefarm's diffuse term is `kd E`, Mitsuba's `reflectance / pi E`, so the floor's reflectance is
`pi kd`; the point light's intensity is the same radiant intensity in both (tilefarm with inverse-square
falloff); the glass is Mitsuba's `dielectric` with the same index, the mirror its `conductor` of material
`none` (reflecting all); Mitsuba's film has a box filter, as tilefarm's grid of samples is a box. Pixels that see
the specular object are left out of the error (a Whitted glass or mirror is not a path-traced one), so what is
compared is the floor: direct light, the shadow and the caustic.

The error is the median over 8 x 8 blocks of |mean(test) - mean(reference)| / mean(reference), in luminance.
A check comes first: with the object taken out the floor is direct light alone, which tilefarm computes exactly,
so `farm render` must agree with Mitsuba's `direct` integrator there to 0.5% (the conversion is right).

Usage: python3 -m venv .mitsuba && .mitsuba/bin/pip install mitsuba numpy
       .mitsuba/bin/python bench/caustic_reference.py [--scene ball|mirror] [--reference-spp N] [--out DIR]
It needs `target/release/farm` (cargo build --release --bin farm, or `--farm PATH`) and prints one JSON object
per measurement. `--check-only` runs the conversion check alone (CI does, with the debug binary).
"""

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from far_scenes import icosphere  # noqa: E402  (the far-from-the-origin tables' glass ball, the same mesh code)

ROOT = Path(__file__).resolve().parent.parent

SIZE = 96
KD = 0.25

# Per scene: the light, the camera, the specular object's material in both renderers, and the max_depth at which
# Mitsuba's particle tracer carries the light the beam method models (a light's specular paths ending on the
# floor; more bounces add what a Whitted renderer leaves out, which the max_depth 7 reference holds). For the
# ball that is 5 (one transmission and one internal reflection; 6 and 7 add the floor's light sent back through
# the ball); the cup's caustic takes up to several reflections inside it, which no max_depth separates from the
# floor's light sent back by the mirror, so its only reference is max_depth 7, full transport.
SCENES = {
    "ball": {"light": (0.0, 2.0, -0.8), "intensity": 4.0, "eye": (0.0, 1.4, 2.4), "look_at": (0.0, 0.0, 0.35),
             "fov_y": 30.0, "modelled_depth": 5,
             "material": "kd = 0\nkr = 1\nkt = 1\nior = 1.5\nfresnel = true",
             "bsdf": {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}},
    "mirror": {"light": (0.0, 0.6, 2.2), "intensity": 4.0, "eye": (0.0, 2.2, 1.3), "look_at": (0.0, 0.0, -0.15),
               "fov_y": 35.0, "modelled_depth": 7,
               "material": "kd = 0\nkr = 1",
               "bsdf": {"type": "conductor", "material": "none"}},
}
CENTRE = (0.0, 0.6, 0.0)
RADIUS = 0.4
CUP_RADIUS = 0.6
CUP_HEIGHT = 0.4


def write_meshes(directory):
    """sphere.obj (the ball), cup.obj (the mirror, normals facing its axis) and floor.obj (an 8 x 8 square at
    y = 0, facing up); the specular meshes' triangle counts."""
    points, normals, faces = icosphere(4, RADIUS, CENTRE)
    lines = ["v %.9f %.9f %.9f" % p for p in points]
    lines += ["vn %.9f %.9f %.9f" % n for n in normals]
    lines += ["f %d//%d %d//%d %d//%d" % (a + 1, a + 1, b + 1, b + 1, c + 1, c + 1) for a, b, c in faces]
    (directory / "sphere.obj").write_text("\n".join(lines) + "\n")
    # The half of the cylinder x^2 + z^2 = r^2 behind its axis (z <= 0), 64 columns by 4 rows, wound so that the
    # geometric normal faces the axis like the vertex normals.
    columns, rows = 64, 4
    cup = []
    for j in range(rows + 1):
        for i in range(columns + 1):
            phi = math.pi * (i / columns - 0.5)
            cup.append((CUP_RADIUS * math.sin(phi), CUP_HEIGHT * j / rows, -CUP_RADIUS * math.cos(phi), phi))
    lines = ["v %.9f %.9f %.9f" % p[:3] for p in cup]
    lines += ["vn %.9f 0 %.9f" % (-math.sin(p[3]), math.cos(p[3])) for p in cup]
    cup_faces = []
    for j in range(rows):
        for i in range(columns):
            a, b = j * (columns + 1) + i + 1, j * (columns + 1) + i + 2
            c, d = a + columns + 1, b + columns + 1
            cup_faces += [(a, b, c), (b, d, c)]
    lines += ["f %d//%d %d//%d %d//%d" % (a, a, b, b, c, c) for a, b, c in cup_faces]
    (directory / "cup.obj").write_text("\n".join(lines) + "\n")
    floor = ["v -4 0 -4", "v 4 0 -4", "v 4 0 4", "v -4 0 4", "vn 0 1 0", "f 1//1 3//1 2//1", "f 1//1 4//1 3//1"]
    (directory / "floor.obj").write_text("\n".join(floor) + "\n")
    return {"ball": len(faces), "mirror": len(cup_faces)}


def specular_obj(name):
    return {"ball": "sphere.obj", "mirror": "cup.obj"}[name]


def scene_toml(directory, name, with_object, quality, spp):
    """tilefarm's scene file for scene `name`, its specular object left out unless `with_object`."""
    setup = SCENES[name]
    text = f"""[camera]
eye = {list(setup["eye"])}
look_at = {list(setup["look_at"])}
fov_y = {setup["fov_y"]}

[render]
width = {SIZE}
height = {SIZE}
spp = {spp}
max_depth = 7
ambient = 0
falloff = "inverse_square"
caustic_quality = {quality}

[[light]]
position = {list(setup["light"])}
intensity = {setup["intensity"]}

[material.floor]
kd = {KD}

[material.specular]
{setup["material"]}

[[mesh]]
obj = "floor.obj"
material = "floor"
"""
    if with_object:
        text += f'\n[[mesh]]\nobj = "{specular_obj(name)}"\nmaterial = "specular"\n'
    path = directory / f"scene-{name}-{'with' if with_object else 'without'}-{quality}.toml".replace('"', "")
    path.write_text(text)
    return path


def mitsuba_scene(mi, directory, name, with_object, integrator, spp):
    """The same scene for Mitsuba 3."""
    setup = SCENES[name]
    scene = {
        "type": "scene",
        "integrator": integrator,
        "sensor": {
            "type": "perspective",
            "fov": setup["fov_y"],
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=setup["eye"], target=setup["look_at"], up=(0, 1, 0)),
            "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp, "seed": 7},
        },
        "light": {"type": "point", "position": setup["light"],
                  "intensity": {"type": "rgb", "value": setup["intensity"]}},
        "floor": {"type": "obj", "filename": str(directory / "floor.obj"),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": math.pi * KD}}},
    }
    if with_object:
        scene["specular"] = {"type": "obj", "filename": str(directory / specular_obj(name)), "bsdf": setup["bsdf"]}
    return scene


def render_mitsuba(mi, directory, name, with_object, integrator, spp):
    """The image (height x width x 3, linear) and the render call's seconds."""
    scene = mi.load_dict(mitsuba_scene(mi, directory, name, with_object, integrator, spp))
    started = time.perf_counter()
    image = mi.render(scene, spp=spp)
    seconds = time.perf_counter() - started
    return np.array(image)[:, :, :3], seconds


def render_farm(mi, farm, directory, name, with_object, quality, spp):
    """tilefarm's image (EXR, linear) from the `farm` binary, the whole process's seconds and its statistics."""
    scene = scene_toml(directory, name, with_object, quality, spp)
    out = directory / f"farm-{scene.stem}.exr"
    stats = directory / f"farm-{scene.stem}.json"
    started = time.perf_counter()
    subprocess.run([str(farm), "render", str(scene), "-o", str(out), "--threads", "2", "--stats-json", str(stats)],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    seconds = time.perf_counter() - started
    image = np.array(mi.Bitmap(str(out)))[:, :, :3]
    return image, seconds, json.loads(stats.read_text())


def floor_mask(name):
    """True where a pixel's whole footprint (its corners and centre) misses the specular object, grown by 2%."""
    setup = SCENES[name]
    eye = np.array(setup["eye"])
    forward = np.array(setup["look_at"]) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.array([0.0, 1.0, 0.0]))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = math.tan(math.radians(setup["fov_y"]) / 2.0)
    mask = np.ones((SIZE, SIZE), dtype=bool)
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    for dy, dx in [(0.0, 0.0), (0.5, 0.5), (-0.5, 0.5), (0.5, -0.5), (-0.5, -0.5)]:
        u = ((xs + 0.5 + dx) / SIZE * 2.0 - 1.0) * half
        v = (1.0 - (ys + 0.5 + dy) / SIZE * 2.0) * half
        d = forward[None, None, :] + u[..., None] * right + v[..., None] * up
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        if name == "ball":
            oc = eye - np.array(CENTRE)
            b = np.sum(d * oc, axis=2)
            c = np.dot(oc, oc) - (RADIUS * 1.02) ** 2
            mask &= (b * b - c) < 0.0
        else:
            # Either crossing of the cylinder grown by 2% (in x and z only) inside its height, behind its axis.
            a = d[..., 0] ** 2 + d[..., 2] ** 2
            b = eye[0] * d[..., 0] + eye[2] * d[..., 2]
            c = eye[0] ** 2 + eye[2] ** 2 - (CUP_RADIUS * 1.02) ** 2
            disc = b * b - a * c
            hit = np.zeros_like(disc, dtype=bool)
            for sign in (-1.0, 1.0):
                t = (-b + sign * np.sqrt(np.maximum(disc, 0.0))) / np.maximum(a, 1e-12)
                y = eye[1] + t * d[..., 1]
                z = eye[2] + t * d[..., 2]
                hit |= (disc > 0) & (t > 0) & (y > -0.01) & (y < CUP_HEIGHT * 1.02 + 0.01) & (z < 0.02)
            mask &= ~hit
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
    parser.add_argument("--scene", choices=sorted(SCENES), default="ball")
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
    name = args.scene
    triangles = write_meshes(args.out)[name]
    mask = floor_mask(name)
    everything = np.ones((SIZE, SIZE), dtype=bool)
    modelled = SCENES[name]["modelled_depth"]

    def say(record):
        print(json.dumps({"scene": name, **record}), flush=True)

    # The conversion, on direct light alone (no object): tilefarm is exact there, Mitsuba's direct integrator
    # converges fast.
    farm_floor, _, _ = render_farm(mi, args.farm, args.out, name, False, '"medium"', 16)
    direct, direct_s = render_mitsuba(mi, args.out, name, False, {"type": "direct"}, 1024)
    error, blocks = block_error(farm_floor, direct, everything)
    say({"check": "direct light, no specular object", "median_block_error": error, "blocks": blocks,
         "mitsuba_s": direct_s})
    if error > 0.005:
        sys.exit(f"the conversion is off: direct light differs from Mitsuba's by {100 * error:.2f}% (> 0.5%)")
    if args.check_only:
        return 0

    # Two references: at the modelled depth the ptracer carries the light the beam method models; max_depth 7
    # adds what a Whitted renderer leaves out (light the lit floor sends back through the object, more bounces).
    references = {}
    for depth in sorted({modelled, 7}):
        path = args.out / f"reference-{name}-depth{depth}-{args.reference_spp}.npy"
        if path.exists():
            references[depth] = np.load(path)
            continue
        references[depth], seconds = render_mitsuba(mi, args.out, name, True,
                                                    {"type": "ptracer", "max_depth": depth}, args.reference_spp)
        np.save(path, references[depth])
        say({"reference": "ptracer", "max_depth": depth, "spp": args.reference_spp, "seconds": seconds})
    # The reference's own noise: the ptracer's error below falls as 1 / sqrt(spp) against it, so the reference
    # (16 times the curve's last sample count) has about a quarter of the last point's error.
    say({"specular_triangles": triangles, "floor_blocks": block_error(references[7], references[7], mask)[1],
         "modelled_depth": modelled, "depth 7 against modelled": block_error(references[7], references[modelled],
                                                                              mask)[0]})

    for spp in [int(s) for s in args.ptracer_spp.split(",")]:
        image, seconds = render_mitsuba(mi, args.out, name, True, {"type": "ptracer", "max_depth": modelled}, spp)
        say({"renderer": "mitsuba ptracer", "spp": spp, "seconds": seconds,
             "median_block_error": block_error(image, references[modelled], mask)[0]})
    for level in [int(s) for s in args.levels.split(",")]:
        image, seconds, stats = render_farm(mi, args.farm, args.out, name, True, level, 16)
        say({"renderer": "tilefarm beams", "level": level, "seconds": seconds,
             "median_block_error": block_error(image, references[modelled], mask)[0],
             "against depth 7": block_error(image, references[7], mask)[0],
             "caustic_pass_s": stats["caustic_pass_s"], "caustic_triangles": stats["caustic_triangles"],
             "lost_fraction": stats["caustic_lost_fraction"]})


if __name__ == "__main__":
    sys.exit(main())
