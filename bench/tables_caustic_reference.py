"""Table 14 of BENCHMARKS.md: the beam method's caustic presets against Mitsuba 3's particle tracer at equal
error, on the glass ball of `bench/caustic_reference.py` (which renders both and prints the figures as JSON).

Its two references (262,144 spp of the ptracer at max_depth 5 and 7, about 9 minutes) are kept in
bench-out/caustic-reference and reused while the scene does not change.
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
              ["measured", "renderer", "setting", "seconds", "error against ptracer max_depth 5",
               "error against max_depth 7", "caustic triangles", "lost flux", "command"])
    t.intro = ["A glass icosphere of the script's own tessellation (radius 0.4, 5,120 triangles, its vertex normals, "
               "n = 1.5 with Fresnel) focusing a point light onto a diffuse floor (`kd` 0.25, Mitsuba's reflectance "
               "`pi kd`), a 96 x 96 view; both renderers read the same OBJ files, pixels that see the ball are left "
               "out, and the error is the median over the floor's whole 8 x 8 blocks of the blocks' relative error in "
               f"luminance, against the ptracer at {REFERENCE_SPP:,} spp. `max_depth` 5 carries the light the beam "
               "method models (a light's specular paths ending on the floor); 7 adds what a Whitted renderer leaves "
               "out (the lit floor's light sent back through the ball, more internal reflections). Mitsuba "
               "`scalar_rgb` on both cores, its render call timed; `farm render --threads 2 --spp 16` timed as the "
               "whole process."]
    cmd = [PY, SCRIPT, "--reference-spp", REFERENCE_SPP, "--out", os.path.join(OUT, "caustic-reference"),
           "--farm", FARM, "--levels", ",".join(map(str, LEVELS)), "--ptracer-spp", ",".join(map(str, PTRACER_SPP))]
    if not mitsuba_available():
        t.notes.append("Mitsuba 3 did not install in .peers (`pip install mitsuba`): nothing measured.")
        return t.done()
    records = run_json_lines(cmd)
    check = next(r for r in records if "check" in r)
    spread = next(r for r in records if "depth 7 against depth 5" in r)
    ptracer = [r for r in records if r.get("renderer", "").startswith("mitsuba")]
    beams = [r for r in records if r.get("renderer") == "tilefarm beams"]
    for r in ptracer:
        t.row("time, error", "Mitsuba 3 ptracer, max_depth 5", f"{r['spp']:,} spp", f"{r['seconds']:.3f}",
              f"{100 * r['median_block_error']:.2f}%", "", "", "", code(cmd))
    names = {1: "1 (low)", 2: "2 (medium, the default)", 3: "3 (high)"}
    for r in beams:
        t.row("time, error", "tilefarm beams", f"caustic_quality {names.get(r['level'], r['level'])}",
              f"{r['seconds']:.3f}", f"{100 * r['median_block_error']:.2f}%", f"{100 * r['against depth 7']:.2f}%",
              f"{r['caustic_triangles']:,}", f"{100 * r['lost_fraction']:.2f}%", code(cmd))
    t.notes.append(f"The scene conversion: with the ball taken out, `farm render` and Mitsuba's `direct` integrator "
                   f"differ by {100 * check['median_block_error']:.4f}% (the script stops above 0.5%). The two "
                   f"references differ by {100 * spread['depth 7 against depth 5']:.2f}%.")
    curve = [(r["seconds"], r["median_block_error"]) for r in ptracer]
    met = []
    for error in ERRORS:
        ours = [r for r in beams if r["median_block_error"] <= error]
        theirs = seconds_at(curve, error)
        if not ours or theirs is None:
            continue
        cheapest = min(ours, key=lambda r: r["seconds"])
        ratio = theirs / cheapest["seconds"]
        met.append(ratio >= 2.0)
        t.notes.append(f"To {100 * error:g}%: the ptracer {theirs:.2f} s (interpolated log-log), tilefarm "
                       f"{cheapest['seconds']:.2f} s at level {cheapest['level']} "
                       f"({100 * cheapest['median_block_error']:.2f}%): {ratio:.1f}x"
                       + ("" if ratio >= 2.0 else " (**below the issue's 2x**: tilefarm's cheapest run is already "
                                                 "far below this error, and its fixed cost is the whole process)"))
    t.notes.append("The issue's target, at least 2x faster from 5% down to 1%: " +
                   ("reached at every level." if met and all(met) else "**not reached at every level**."))
    best = min(beams, key=lambda r: r["median_block_error"])
    t.notes.append(f"The finest preset reaches {100 * best['median_block_error']:.2f}% against max_depth 5 (the "
                   "issue asks for 0.5%); against max_depth 7 every preset stays at "
                   f"{100 * min(r['against depth 7'] for r in beams):.1f}% to "
                   f"{100 * max(r['against depth 7'] for r in beams):.1f}%, the light it does not model.")
    t.data = {"ptracer": [{"spp": r["spp"], "seconds": r["seconds"], "error": r["median_block_error"]}
                          for r in ptracer],
              "beams": [{"level": r["level"], "seconds": r["seconds"], "error": r["median_block_error"],
                         "error_full": r["against depth 7"]} for r in beams]}
    return t.done()
