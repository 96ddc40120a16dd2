"""Table 14 of BENCHMARKS.md: the beam method's caustic presets against Mitsuba 3's particle tracer at equal
error, on the glass ball and the mirror cup of `bench/caustic_reference.py` (which renders both and prints the
figures as JSON).

Its references (262,144 spp of the ptracer, about 4.5 minutes each: max_depth 5 and 7 for the ball, 7 for the
cup) are kept in bench-out/caustic-reference and reused while the scenes do not change.
"""
import math
import os
import subprocess

from common import FARM, OUT, PY, ROOT, Table, code, run_json_lines

SCRIPT = os.path.join(ROOT, "bench", "caustic_reference.py")
REFERENCE_SPP = 262144
PTRACER_SPP = [64, 256, 1024, 4096, 16384]
LEVELS = [1, 2, 3, 4, 5, 6]
ERRORS = [0.05, 0.02, 0.01]


def mitsuba_available():
    return os.path.exists(PY) and subprocess.run([PY, "-c", "import mitsuba"], capture_output=True).returncode == 0


def seconds_at(curve, error):
    """The time a curve of (seconds, error) points takes to reach `error`, interpolated log-log between its
    points (None beyond its ends)."""
    for (t0, e0), (t1, e1) in zip(curve, curve[1:]):
        if e1 <= error <= e0:
            f = math.log(e0 / error) / math.log(e0 / e1)
            return math.exp(math.log(t0) + f * math.log(t1 / t0))
    return None


def caustic_reference():
    t = Table("caustic_reference", "14. Caustics against Mitsuba 3's particle tracer: time to the same error",
              ["measured", "scene", "renderer", "setting", "seconds", "error against the ptracer at the modelled depth",
               "error against max_depth 7", "caustic triangles", "lost flux", "command"])
    t.intro = ["Two scenes of `bench/caustic_reference.py`, each over a diffuse floor (`kd` 0.25, Mitsuba's "
               "reflectance `pi kd`) lit by a point light, a 96 x 96 view, both renderers reading the same OBJ files "
               "of the script's own tessellation: `ball`, a glass icosphere (radius 0.4, 5,120 triangles, its vertex "
               "normals, n = 1.5 with Fresnel) focusing the light; `mirror`, a concave half-cylinder mirror (radius "
               "0.6, 512 triangles) standing on the floor, the coffee cup's cardioid. Pixels that see the object are "
               "left out; the error is the median over the floor's whole 8 x 8 blocks of the blocks' relative error "
               f"in luminance, against the ptracer at {REFERENCE_SPP:,} spp. The modelled depth is the max_depth "
               "whose light the beam method models: 5 for the ball (one transmission and one internal reflection); "
               "7 for the cup, whose caustic takes several reflections, which no max_depth separates from what "
               "7 adds (the lit floor's light sent back through or by the object, which a Whitted renderer leaves "
               "out). Mitsuba `scalar_rgb` on both cores, its render call timed; `farm render --threads 2 --spp 16` "
               "timed as the whole process."]
    if not mitsuba_available():
        t.notes.append("Mitsuba 3 did not install in .peers (`pip install mitsuba`): nothing measured.")
        return t.done()
    names = {1: "1 (low)", 2: "2 (medium, the default)", 3: "3 (high)"}
    t.data = {}
    verdicts = []
    for scene in ["ball", "mirror"]:
        cmd = [PY, SCRIPT, "--scene", scene, "--reference-spp", REFERENCE_SPP, "--out",
               os.path.join(OUT, "caustic-reference"), "--farm", FARM, "--levels", ",".join(map(str, LEVELS)),
               "--ptracer-spp", ",".join(map(str, PTRACER_SPP))]
        records = run_json_lines(cmd)
        check = next(r for r in records if "check" in r)
        spread = next(r for r in records if "depth 7 against modelled" in r)
        ptracer = [r for r in records if r.get("renderer") == "mitsuba ptracer"]
        beams = [r for r in records if r.get("renderer") == "tilefarm beams"]
        depth = spread["modelled_depth"]
        for r in ptracer:
            t.row("time, error", scene, f"Mitsuba 3 ptracer, max_depth {depth}", f"{r['spp']:,} spp",
                  f"{r['seconds']:.3f}", f"{100 * r['median_block_error']:.2f}%", "", "", "", code(cmd))
        for r in beams:
            t.row("time, error", scene, "tilefarm beams", f"caustic_quality {names.get(r['level'], r['level'])}",
                  f"{r['seconds']:.3f}", f"{100 * r['median_block_error']:.2f}%",
                  f"{100 * r['against depth 7']:.2f}%", f"{r['caustic_triangles']:,}",
                  f"{100 * r['lost_fraction']:.2f}%", code(cmd))
        spread_text = (f"; the max_depth {depth} and 7 references differ by "
                       f"{100 * spread['depth 7 against modelled']:.2f}%" if depth != 7 else "")
        t.notes.append(f"{scene}: the scene conversion, with the object taken out: `farm render` and Mitsuba's "
                       f"`direct` integrator differ by {100 * check['median_block_error']:.4f}% (the script stops "
                       f"above 0.5%){spread_text}.")
        curve = [(r["seconds"], r["median_block_error"]) for r in ptracer]
        for error in ERRORS:
            ours = [r for r in beams if r["median_block_error"] <= error]
            theirs = seconds_at(curve, error)
            if not ours or theirs is None:
                t.notes.append(f"{scene}, to {100 * error:g}%: " + ("tilefarm reaches it at no level" if not ours
                                                                   else "outside the ptracer's curve") + ".")
                verdicts.append(False)
                continue
            cheapest = min(ours, key=lambda r: r["seconds"])
            ratio = theirs / cheapest["seconds"]
            verdicts.append(ratio >= 2.0)
            t.notes.append(f"{scene}, to {100 * error:g}%: the ptracer {theirs:.2f} s (interpolated log-log), "
                           f"tilefarm {cheapest['seconds']:.2f} s at level {cheapest['level']} "
                           f"({100 * cheapest['median_block_error']:.2f}%): {ratio:.1f}x"
                           + ("" if ratio >= 2.0 else " (**below the issue's 2x**)"))
        best = min(beams, key=lambda r: r["median_block_error"])
        t.notes.append(f"{scene}: the finest preset's error is {100 * best['median_block_error']:.2f}% (the issue "
                       f"asks for 0.5%); against max_depth 7, {100 * min(r['against depth 7'] for r in beams):.1f}% "
                       f"to {100 * max(r['against depth 7'] for r in beams):.1f}%.")
        t.data[scene] = {"depth": depth,
                         "ptracer": [{"spp": r["spp"], "seconds": r["seconds"], "error": r["median_block_error"]}
                                     for r in ptracer],
                         "beams": [{"level": r["level"], "seconds": r["seconds"], "error": r["median_block_error"],
                                    "error_full": r["against depth 7"]} for r in beams]}
    t.notes.append("The issue's target, tilefarm at least 2x faster than the ptracer from 5% down to 1% on both "
                   "scenes: " + ("reached." if verdicts and all(verdicts) else "**not reached everywhere**."))
    return t.done()
