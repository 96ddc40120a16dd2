"""Tables 4, 5 and 8 of BENCHMARKS.md: anti-aliasing against a 256-spp reference, the caustic pass's speed against
error (and against the main pass), and the render throughput by ray kind.
"""
import json
import os

from common import EXAMPLES, FARM, OUT, ROOT, Table, code, run, run_json, run_json_lines

IMAGES = os.path.join(OUT, "images")
NEFERTITI_GLASS = os.path.join(ROOT, "bench", "caustics", "nefertiti-glass.toml")
NEFERTITI = os.path.join(ROOT, "bench", "scenes", "nefertiti.toml")


def farm_render(name, *flags, scene=None, binary=FARM):
    """`farm render` (of `binary`) with `--stats-json`; returns its report and the command."""
    os.makedirs(IMAGES, exist_ok=True)
    stats = os.path.join(IMAGES, name + ".json")
    cmd = [binary, "render", *([scene] if scene else []), *flags, "--stats-json", stats]
    run(cmd)
    with open(stats) as file:
        return json.load(file), cmd


def anti_aliasing(width=320, height=240):
    """Table 4: spp 1 to 64 against 256 spp, default scene."""
    t = Table("anti_aliasing", "4. Anti-aliasing: samples per pixel against a 256-spp reference (default scene)",
              ["measured", "scene", "spp", "render s", "render / 256-spp render", "RMSE", "RMSE / mean",
               "largest pixel error", "8-bit PNG: pixels off by > 1 code (largest difference)", "command"])
    t.intro = [f"`farm render` of the built-in default scene at **{width} x {height}** (a quarter of its 640 x 480, so "
               "the 256-spp reference fits in this run) on all cores, written as linear EXR; `image_error` compares "
               "each image with the reference over every channel of every pixel (linear radiance, no tone "
               "mapping). \"render s\" is `render_s` of `--stats-json`: the tiles alone, after preparing (octree and "
               "caustic pass) and before encoding."]
    size = ["--width", str(width), "--height", str(height)]
    reference_exr = os.path.join(IMAGES, "aa-256.exr")
    reference, ref_cmd = farm_render("aa-256", "-o", reference_exr, *size, "--spp", "256")
    data = []
    for spp in [1, 4, 9, 16, 64]:
        exr = os.path.join(IMAGES, f"aa-{spp}.exr")
        report, cmd = farm_render(f"aa-{spp}", "-o", exr, *size, "--spp", str(spp))
        error = run_json([os.path.join(EXAMPLES, "image_error"), reference_exr, exr])
        data.append({"spp": spp, "render_s": report["render_s"], "rmse": error["rmse"], "max": error["max_abs"],
                     "mean": error["reference_mean"], "off": error["png_pixels_off_by_more_than_1"], "code": error["png_largest_code_difference"],
                     "reference_max": error["reference_max"]})
        t.row("render time; error against 256 spp", f"default, {width}x{height}", spp, f"{report['render_s']:.3f}",
              f"{report['render_s'] / reference['render_s']:.3f}", f"{error['rmse']:.3e}",
              f"{error['rmse'] / error['reference_mean']:.4f}", f"{error['max_abs']:.3f}",
              f"{100 * error['png_pixels_off_by_more_than_1']:.1f}% ({error['png_largest_code_difference']})", code(cmd) + "; `$X/image_error $O/images/aa-256.exr "
              f"$O/images/aa-{spp}.exr`")
    t.row("reference", f"default, {width}x{height}", 256, f"{reference['render_s']:.3f}", "1", "0", "0", "0", "0% (0)",
          code(ref_cmd))
    four = next(r for r in data if r["spp"] == 4)
    sixteen = next(r for r in data if r["spp"] == 16)
    t.notes.append(f"From 1 to 4 spp the RMSE falls {data[0]['rmse'] / four['rmse']:.1f}x for "
                   f"{four['render_s'] / data[0]['render_s']:.1f}x the time; from 4 to 16, "
                   f"{four['rmse'] / sixteen['rmse']:.1f}x for {sixteen['render_s'] / four['render_s']:.1f}x. Errors are "
                   f"in linear, unclamped radiance: the reference's mean channel value is {four['mean']:.3f} and its "
                   f"brightest {four['reference_max']:.1f}, so the largest pixel error comes from the few pixels far "
                   "above 1 (which an 8-bit PNG clips to white) and does not fall steadily with spp.")
    t.data = {"rows": data, "reference_s": reference["render_s"], "width": width, "height": height}
    return t.done()


def caustic_errors():
    """Table 5: subdivision limit and mesh resolution against the closed forms (mirror, slab)."""
    t = Table("caustic_errors", "5. Caustics: subdivision limit and specular mesh against the closed-form check points",
              ["measured", "scene", "mesh", "limit", "irradiance", "pass s", "beams", "caustic triangles",
               "lost flux", "errors at the check points", "worst", "command"])
    t.intro = ["The check scenes of `core/tests/caustics_mirror.rs` and `caustics_slab.rs` built in code (I = 10, "
               "inverse-square falloff, a diffuse floor z = 0), beams starting as whole mesh triangles "
               "(`max_beam_solid_angle` off), other parameters the defaults. Errors are (caustic - closed form) / "
               "closed form at the issue's points: mirror (x = -1, y in [-1, 1], z in [0, 3], light (0, 0, 1)) at "
               "(0, 0), (1, 0), (1, 1), (2, 0.5) = 0.8944, 0.3162, 0.2741, 0.1396; slab (n = 1.5, z in [1, 1.5], "
               "Fresnel, light (0, 0, 2.5)) at r = 0, 0.5, 1, 2 = 1.6927, 1.5933, 1.3442, 0.7713. \"mesh\" is the "
               "mirror's ny x nz cells or the slab's top n x n; \"lost flux\" the share of the launched flux the "
               "pass could not place."]
    cmd = [os.path.join(EXAMPLES, "caustics_bench"), "errors", "--json"]
    rows = run_json_lines(cmd)
    for r in rows:
        errors = ", ".join(f"{100 * e:+.2f}%" for e in r["errors"])
        t.row("pass time; error", r["case"], r["mesh"], r["limit"], r["irradiance"], f"{r['pass_s']:.3f}", r["beams"],
              r["caustic_triangles"], f"{100 * r['lost_fraction']:.3f}%", errors, f"{100 * r['worst']:.2f}%", code(cmd))
    for case in ["mirror", "slab"]:
        finest = [r for r in rows if r["case"] == case and r["limit"] == 4]
        by_mode = {m: [r for r in finest if r["irradiance"] == m] for m in ["Constant", "Interpolated"]}
        worst = {m: ", ".join(f"{100 * r['worst']:.2g}%" for r in v) for m, v in by_mode.items()}
        t.notes.append(f"{case}, limit 4, worst error as the mesh is refined: interpolated {worst['Interpolated']}; "
                       f"constant {worst['Constant']}.")
    t.notes.append("The irradiance mode decides the accuracy at the same pass time; the subdivision limit decides "
                   "the lost flux (where beams disagree), not the check points' values.")
    t.data = {"rows": rows, "threads": rows[0]["threads"] if rows else 0}
    return t.done()


def caustic_passes():
    """Table 5b: the caustic pass against the main render, default scene, the slab and a 100k-triangle glass."""
    t = Table("caustic_passes", "5b. Caustics: the caustic pass against the main render pass",
              ["measured", "scene", "settings", "caustic pass s", "render s", "pass / render", "beams",
               "caustic triangles", "lost flux", "command"])
    t.intro = ["`farm render --stats-json` (`caustic_pass_s` against `render_s`, both on all cores) at 640 x 480, "
               "and `caustics_bench passes slab` for the slab check scene (its top as 40 x 40 cells) with the "
               "default parameters and the limit changed."]
    data = []
    for label, scene, flags in [("default scene", None, []),
                                ("nefertiti as glass (99,938 triangles)", NEFERTITI_GLASS, []),
                                ("nefertiti as glass (99,938 triangles)", NEFERTITI_GLASS, ["--spp", "1"])]:
        tag = "pass-" + ("default" if scene is None else "nefertiti") + "-".join(flags)
        r, cmd = farm_render(tag, "-o", os.path.join(IMAGES, tag + ".png"), *flags, scene=scene)
        data.append({"scene": label, "spp": r["spp"], "pass_s": r["caustic_pass_s"], "render_s": r["render_s"]})
        t.row("caustic pass against render", label, f"640x480, spp {r['spp']}, defaults", f"{r['caustic_pass_s']:.3f}",
              f"{r['render_s']:.3f}", f"{r['caustic_pass_s'] / r['render_s']:.2f}", r["caustic_beams"],
              r["caustic_triangles"], f"{100 * r['caustic_lost_fraction']:.3f}%", code(cmd))
    cmd = [os.path.join(EXAMPLES, "caustics_bench"), "passes", "slab", "--json"]
    for r in run_json_lines(cmd):
        data.append({"scene": "slab", "limit": r["limit"], "pass_s": r["pass_s"], "render_s": r["render_s"]})
        t.row("caustic pass against render", "slab check scene",
              f"640x480, spp 1, limit {r['limit']}, {r['irradiance']}, min weight {r['min_weight']:g}",
              f"{r['pass_s']:.3f}", f"{r['render_s']:.3f}", f"{r['pass_s'] / r['render_s']:.2f}", r["beams"],
              r["caustic_triangles"], f"{100 * r['lost_fraction']:.3f}%", code(cmd))
    for d in data[:3]:
        verdict = "shorter" if d["pass_s"] < d["render_s"] else "**longer**"
        t.notes.append(f"{d['scene']} at spp {d['spp']}: the pass is {verdict} than the render "
                       f"({d['pass_s']:.2f} s against {d['render_s']:.2f} s).")
    t.data = {"rows": data}
    return t.done()


def render_throughput():
    """Table 8: rays by kind and Mrays/s, default scene and a 100k-triangle scene, 1 and 2 threads."""
    t = Table("render_throughput", "8. Render throughput by ray kind",
              ["measured", "scene", "triangles", "settings", "threads", "primary", "shadow", "reflected",
               "refracted", "render s", "Mrays/s", "command"])
    t.intro = ["`farm render --stats-json`, 640 x 480, one run each (`bench/render.py` takes the best of 3). "
               "`max_depth 0` rows trace primary and shadow rays only."]
    data = []
    for label, scene in [("default (Cornell box)", None), ("bench/scenes/nefertiti.toml", NEFERTITI)]:
        for settings, flags in [("scene's spp and depth", []), ("max_depth 0", ["--max-depth", "0"])]:
            for threads in [1, 2]:
                r, cmd = farm_render("throughput", "-o", os.path.join(IMAGES, "throughput.png"), *flags,
                                     "--threads", str(threads), scene=scene)
                rays = r["rays"]
                data.append({"scene": label, "settings": settings, "threads": threads, "mrays": r["mrays_per_s"]})
                t.row("rays by kind, Mrays/s", label, r["triangles"], f"{settings} (spp {r['spp']})", threads,
                      rays["primary"], rays["shadow"], rays["reflected"], rays["refracted"], f"{r['render_s']:.3f}",
                      f"{r['mrays_per_s']:.2f}", code(cmd))
    t.data = {"rows": data}
    return t.done()
