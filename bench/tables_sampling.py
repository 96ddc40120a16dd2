"""Table 12 of BENCHMARKS.md (issue 17): adaptive sampling against the grid, threshold by max level, on the default
scene and the 100,000-triangle glass nefertiti, against a 1024-spp grid reference (32 x 32 a pixel, finer than any
level compared).

The references take minutes, so they are cached in bench-out/references/, keyed by a hash of what decides their
pixels: the renderer's sources (core/src and core/assets), the scene's files and the settings. A change to any of
them renders the reference again.
"""
import glob
import hashlib
import json
import os

from common import EXAMPLES, OUT, ROOT, Table, code, run_json
from tables_render import IMAGES, NEFERTITI_GLASS, farm_render

REFERENCES = os.path.join(OUT, "references")
REFERENCE_SPP = 1024
SIZE = (320, 240)
GRID = [1, 4, 16, 64]
THRESHOLDS = [0.3, 0.1, 0.03]
LEVELS = [2, 3, 4]
# The defaults of core/src/scene/sampling.rs (Adaptive::DEFAULT_THRESHOLD, DEFAULT_MAX_LEVEL), checked by the rows.
DEFAULT = (0.1, 4)
SCENES = [("default scene", None, [os.path.join(ROOT, "core", "assets", "default-scene")]),
          ("nefertiti as glass", NEFERTITI_GLASS, [os.path.join(ROOT, "bench", "caustics"),
                                                    os.path.join(ROOT, "..", "shared", "scenes", "models",
                                                                 "nefertiti.obj")])]


def renderer_hash():
    """A hash of the renderer's sources: what a reference image depends on besides its scene."""
    digest = hashlib.sha256()
    files = sorted(glob.glob(os.path.join(ROOT, "core", "src", "**", "*.rs"), recursive=True) +
                   glob.glob(os.path.join(ROOT, "core", "assets", "**", "*"), recursive=True))
    for path in files:
        if os.path.isfile(path):
            digest.update(os.path.relpath(path, ROOT).encode())
            with open(path, "rb") as file:
                digest.update(file.read())
    return digest.hexdigest()


def scene_hash(paths):
    digest = hashlib.sha256()
    for root in paths:
        files = [root] if os.path.isfile(root) else sorted(glob.glob(os.path.join(root, "**", "*"), recursive=True))
        for path in files:
            if os.path.isfile(path):
                digest.update(os.path.basename(path).encode())
                with open(path, "rb") as file:
                    digest.update(file.read())
    return digest.hexdigest()


def reference(tag, scene, paths, size, renderer):
    """The 1024-spp reference EXR of a scene, rendered unless the cache has it; returns (path, seconds, cached)."""
    os.makedirs(REFERENCES, exist_ok=True)
    key = hashlib.sha256(f"{renderer} {scene_hash(paths)} {size} {REFERENCE_SPP}".encode()).hexdigest()[:16]
    exr = os.path.join(REFERENCES, f"{tag}-{key}.exr")
    meta = exr[:-4] + ".json"
    if os.path.exists(exr) and os.path.exists(meta):
        with open(meta) as file:
            return exr, json.load(file)["render_s"], True
    report, _ = farm_render(f"sampling-{tag}-reference", "-o", exr, *size, "--spp", str(REFERENCE_SPP), scene=scene)
    with open(meta, "w") as file:
        json.dump({"render_s": report["render_s"]}, file)
    return exr, report["render_s"], False


def sampling():
    """Table 12: grid spp against adaptive threshold x max level, error against 1024 spp."""
    t = Table("sampling", "12. Adaptive sampling against the grid: rays, time and error against a 1024-spp reference",
              ["measured", "scene", "sampling", "rays a pixel", "levels reached (pixels at level 0, 1, ...)",
               "render s", "render / grid spp 64", "RMSE", "RMSE / grid spp 64's", "largest pixel error",
               "8-bit PNG: pixels off by > 1 code", "command"])
    width, height = SIZE
    size = ["--width", str(width), "--height", str(height)]
    t.intro = [f"`farm render` at **{width} x {height}** on all cores, written as linear EXR, against a "
               f"{REFERENCE_SPP}-spp grid (32 x 32 a pixel) of the same scene; `image_error` compares every channel "
               "of every pixel in linear radiance. \"rays a pixel\" counts primary rays (`rays_per_pixel` of "
               "`--stats-json`), adaptive tiles' border corners (traced by both tiles) included; \"render s\" is "
               "`render_s`, the tiles alone. Adaptive rows are `--sampling adaptive --threshold T --max-level K`; "
               "\"no object edges\" renders a copy of the scene file with `object_edges = false`. Times are one run "
               "each, the best of 3 for grid spp 64 and the defaults, whose ratio is the issue's target. The references "
               "are cached in `$O/references/`, keyed by a hash of core/src, core/assets and the scene's files."]
    renderer = renderer_hash()
    data = {}
    for label, scene, paths in SCENES:
        tag = "default" if scene is None else "nefertiti"
        ref_exr, ref_s, cached = reference(tag, scene, paths, size, renderer)
        rows = []

        def measure(name, flags, scene_file=scene, runs=1):
            exr = os.path.join(IMAGES, f"sampling-{tag}-{name}.exr")
            if "--sampling" in flags and flags[flags.index("--sampling") + 1] == "adaptive":
                flags = flags + ["--sampling-map", exr[:-4] + "-map.png"]
            # The same bytes every run; the best time of `runs` for the rows the verdict compares.
            reports = [farm_render(f"sampling-{tag}-{name}", "-o", exr, *size, *flags, scene=scene_file)
                       for _ in range(runs)]
            report, cmd = min(reports, key=lambda pair: pair[0]["render_s"])
            error = run_json([os.path.join(EXAMPLES, "image_error"), ref_exr, exr])
            row = {"name": name, "rays_per_pixel": report["rays_per_pixel"], "levels": report["levels"],
                   "render_s": report["render_s"], "rmse": error["rmse"], "max": error["max_abs"],
                   "off": error["png_pixels_off_by_more_than_1"], "sampling": report["sampling"],
                   "cmd": code(cmd) + f"; `$X/image_error {ref_exr.replace(OUT, '$O')} $O/images/sampling-{tag}-{name}.exr`"}
            rows.append(row)
            return row

        for spp in GRID:
            measure(f"grid-{spp}", ["--sampling", "grid", "--spp", str(spp)], runs=3 if spp == 64 else 1)
        for threshold in THRESHOLDS:
            for level in LEVELS:
                flags = ["--sampling", "adaptive", "--threshold", str(threshold), "--max-level", str(level)]
                measure(f"adaptive-{threshold}-{level}", flags, runs=3 if (threshold, level) == DEFAULT else 1)
        edges_off = os.path.join(IMAGES, f"sampling-{tag}-no-object-edges.toml")
        write_without_object_edges(scene, edges_off)
        measure("adaptive-defaults-no-object-edges", ["--sampling", "adaptive"], scene_file=edges_off)
        grid64 = next(r for r in rows if r["name"] == "grid-64")
        defaults = next(r for r in rows if r["name"] == "adaptive-{}-{}".format(*DEFAULT))
        defaults["default"] = True
        probe, _ = farm_render(f"sampling-{tag}-probe", "-o", os.path.join(IMAGES, "probe.png"), "--width", "8",
                               "--height", "8", "--sampling", "adaptive")
        assert probe["sampling"] == defaults["sampling"], ("DEFAULT is not the renderer's default", probe["sampling"])
        # Where the defaults' error is: in the pixels they left at level 0, or in those they split, and the grid's
        # error in the same pixels.
        defaults_map = os.path.join(IMAGES, f"sampling-{tag}-{defaults['name']}-map.png")
        split = {}
        for r in (defaults, grid64):
            exr = os.path.join(IMAGES, f"sampling-{tag}-{r['name']}.exr")
            split[r["name"]] = run_json([os.path.join(EXAMPLES, "image_error"), ref_exr, exr, defaults_map])["by_level"]

        for r in rows:
            levels = ", ".join(str(count) for count in r["levels"]) or "-"
            sampling = r["sampling"] + (", **the defaults**" if r is defaults else "")
            t.row("rays, time, error against 1024 spp", label, sampling, f"{r['rays_per_pixel']:.2f}", levels,
                  f"{r['render_s']:.3f}", f"{r['render_s'] / grid64['render_s']:.3f}", f"{r['rmse']:.3e}",
                  f"{r['rmse'] / grid64['rmse']:.2f}", f"{r['max']:.3f}", f"{100 * r['off']:.2f}%", r["cmd"])
        t.row("reference", label, f"spp {REFERENCE_SPP}", REFERENCE_SPP, "-", f"{ref_s:.3f}",
              f"{ref_s / grid64['render_s']:.1f}", "0", "0", "0", "0%",
              ("cached from an earlier run: " if cached else "") + f"`$F render ... -o {ref_exr.replace(OUT, '$O')} "
              f"--width {width} --height {height} --spp {REFERENCE_SPP}`")
        no_edges = next(r for r in rows if r["name"] == "adaptive-defaults-no-object-edges")
        reached = defaults["rmse"] <= grid64["rmse"] and defaults["render_s"] <= 0.25 * grid64["render_s"]
        t.notes.append(
            f"{label}: adaptive with the default knobs ({defaults['sampling']}) has "
            f"{defaults['rmse'] / grid64['rmse']:.2f}x the RMSE of grid spp 64 in "
            f"{defaults['render_s'] / grid64['render_s']:.3f}x its render time, with "
            f"{defaults['rays_per_pixel'] / 64:.3f}x its primary rays: the issue's target (the RMSE of spp 64 in at "
            f"most a quarter of its time) is {'**reached**' if reached else '**not reached**'}. Without object edges "
            f"it takes {no_edges['rays_per_pixel']:.2f} rays a pixel instead of {defaults['rays_per_pixel']:.2f} "
            f"and its RMSE is {no_edges['rmse'] / defaults['rmse']:.2f}x.")
        level0 = {name: next((l for l in levels if l["level"] == 0), None) for name, levels in split.items()}
        ours, grids = level0[defaults["name"]], level0["grid-64"]
        if ours and grids:
            t.notes.append(
                f"{label}: the {100 * ours['pixels'] / (width * height):.1f}% of pixels the defaults leave at level 0 "
                f"(their four corners agree) hold {100 * ours['squared_error_share']:.0f}% of their squared error, at "
                f"an RMSE of {ours['rmse']:.2e} there against grid spp 64's {grids['rmse']:.2e} in the same pixels; "
                f"the split pixels are at {split_rmse(split[defaults['name']]):.2e} against spp 64's "
                f"{split_rmse(split['grid-64']):.2e} (`$X/image_error REFERENCE IMAGE MAP` with the defaults' "
                "sampling map).")
        data[tag] = {"label": label, "rows": rows, "reference_s": ref_s}
    t.notes.append("A square that splits usually goes on to the deepest level (the histograms are nearly all level 0 "
                   "or the deepest): the edges that split it are still there a level down. So the depth sets the "
                   "error at edges and the threshold mainly how many smooth gradients (caustics, highlights) refine.")
    t.data = {"scenes": data, "width": width, "height": height, "default": DEFAULT}
    return t.done()


def split_rmse(by_level):
    """The RMSE over the pixels of levels above 0, from image_error's `by_level`."""
    split = [l for l in by_level if l["level"] > 0]
    pixels = sum(l["pixels"] for l in split)
    return (sum(l["rmse"] ** 2 * l["pixels"] for l in split) / max(pixels, 1)) ** 0.5


def write_without_object_edges(scene, path):
    """A copy of the scene file (the default scene's when `scene` is None) with `object_edges = false`, its mesh
    paths made relative to the copy's directory so it loads from there."""
    source = scene or os.path.join(ROOT, "core", "assets", "default-scene", "scene.toml")
    directory = os.path.dirname(os.path.abspath(source))
    lines = []
    with open(source) as file:
        for line in file:
            stripped = line.strip()
            if stripped.startswith("obj = \""):
                name = stripped[len("obj = \""):-1]
                target = os.path.relpath(os.path.join(directory, name), os.path.dirname(os.path.abspath(path)))
                line = f"obj = \"{target}\"\n"
            lines.append(line)
            if stripped == "[render]":
                lines.append("sampling = \"adaptive\"\nobject_edges = false\n")
    text = "".join(lines)
    # A scene file's spp belongs to the grid; the adaptive copy drops it.
    text = "\n".join(line for line in text.splitlines() if not line.strip().startswith("spp")) + "\n"
    with open(path, "w") as file:
        file.write(text)
