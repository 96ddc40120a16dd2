"""Tables 9 to 11 of BENCHMARKS.md (issue 12): precision far from the origin. Meshes traced where their OBJ files
put them 1e5 away against the same meshes at the origin (speed, triangle tests per ray, agreement with Embree,
cracks at 1e4), the hard-case ray sets of core/tests/octree_hard_cases.rs at the origin and far away (the seed's
traversal against the robust one), and the glass-ball scene's render time and caustics moved far away and on a
floor 1e5 wide, against the same ball at the origin.
"""
import json
import os

from common import EXAMPLES, FARM, OUT, PY, RAYKIT, Table, code, embree_available, model, run, run_json
from far_scenes import FAR, glass_ball_scene, moved_model

JUDGE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "judge_hits.py")

# About 1e5 on each axis, with digits that are not round, so no coordinate is a short binary fraction.
OFFSET_1E5 = (100000.123456, -100000.654321, 100000.918273)
OFFSET_1E4 = (10000.123456, -10000.654321, 10000.918273)
OFFSET_5E4 = (50000.123456, -50000.654321, 50000.918273)


def rays_for(mesh, kind, tag):
    """raykit's rays of `kind` for the mesh file, made once."""
    path = os.path.join(FAR, f"{tag}.{kind}.rays")
    cmd = [PY, RAYKIT, "make-rays", mesh, path, "--kind", kind]
    if not os.path.exists(path):
        run_json(cmd)
    return path


def trace(mesh, rays, tag, repeats=3):
    """`farm trace-rays` on one thread, the best of `repeats` runs (the load on this machine moves single runs by
    10-20%): its report, the hits file and the command."""
    hits = os.path.join(FAR, f"{tag}.hits")
    cmd = [FARM, "trace-rays", mesh, rays, hits, "--threads", "1"]
    best = max((run_json(cmd) for _ in range(repeats)), key=lambda r: r["mrays_per_s"])
    return best, hits, cmd


def far_rays():
    """Table 9: the same meshes and rays of the same kind, at the origin and moved by 1e5."""
    t = Table("far_rays", "9. Far from the origin: meshes traced where their files put them",
              ["measured", "mesh", "rays", "Mrays/s at the origin", "Mrays/s moved by 1e5", "moved / origin",
               "triangle tests per ray at the origin", "moved", "moved / origin", "agreement with Embree, fast / robust mode (moved)",
               "where they differ, right: ours / Embree fast / neither; ours / Embree robust / neither", "command (moved)"])
    t.intro = ["`farm trace-rays --threads 1` (best of 3 runs), robust traversal, default octree, on a shared model "
               f"and on the same model with every `v` line of its OBJ moved by {OFFSET_1E5} in f64 "
               "(`bench/far_scenes.py`), traced where the file puts it (no re-centring); rays from `raykit.py "
               "make-rays` on each file (primary 1024 x 1024, random 10^6). Agreement is `raykit.py compare` of "
               "the moved mesh's hits against Embree's fast and robust modes on the same rays; where ours and Embree's "
               "name different triangles, `bench/judge_hits.py` recomputes both triangles' hits in f64 (vertices rounded to "
               "f32, as both tracers have them) and says whose is the exact nearest (for a miss: whether any triangle "
               "is hit in f64 at all). The watertight rows are raykit's "
               "rays from inside a closed mesh moved by about 1e4, aimed exactly at its edges and vertices: a miss "
               "is a crack."]
    embree = embree_available()
    data = []
    # The bunny scaled to 31 units (69,451 triangles) is the size of the 32-unit, 62,000-triangle mesh.
    for name, scale, label in [("stanford-bunny", 200.0, "stanford-bunny x200"), ("nefertiti", 1.0, "nefertiti"),
                               ("fandisk", 1.0, "fandisk")]:
        tag = name if scale == 1.0 else f"{name}x{scale:g}"
        near_mesh = model(name) if scale == 1.0 else moved_model(name, (0.0, 0.0, 0.0), f"x{scale:g}", scale)
        moved = moved_model(name, OFFSET_1E5, f"1e5x{scale:g}", scale)
        for kind in ["primary", "random"]:
            near_rays = rays_for(near_mesh, kind, tag)
            far_rays_path = rays_for(moved, kind, f"{tag}@1e5")
            near, _, _ = trace(near_mesh, near_rays, f"{tag}.{kind}")
            far, far_hits, cmd = trace(moved, far_rays_path, f"{tag}@1e5.{kind}")
            agreement, judged = "-", "-"
            row = {"model": label, "kind": kind, "near": near["mrays_per_s"], "far": far["mrays_per_s"],
                   "near_tests": near["tests_per_ray"], "far_tests": far["tests_per_ray"]}
            if embree:
                embree_hits = os.path.join(FAR, f"{tag}@1e5.{kind}.embree.hits")
                run_json([PY, RAYKIT, "trace", moved, far_rays_path, embree_hits])
                agree = run_json([PY, RAYKIT, "compare", moved, far_rays_path, far_hits, embree_hits])
                judge = run_json([PY, JUDGE, moved, far_rays_path, far_hits, embree_hits])
                robust_hits = os.path.join(FAR, f"{tag}@1e5.{kind}.embree-robust.hits")
                run_json([PY, RAYKIT, "trace", moved, far_rays_path, robust_hits, "--robust"])
                robust = run_json([PY, RAYKIT, "compare", moved, far_rays_path, far_hits, robust_hits])
                robust_judge = run_json([PY, JUDGE, moved, far_rays_path, far_hits, robust_hits])
                row.update(agreement=agree["agree_frac"], robust_agreement=robust["agree_frac"],
                           ours_right=judge["right_a"] + robust_judge["right_a"],
                           embree_right=judge["right_b"] + robust_judge["right_b"],
                           neither=judge["neither"] + robust_judge["neither"],
                           differing=judge["differing"] + robust_judge["differing"])
                agreement = f"{agree['agree_frac']:.6f} / {robust['agree_frac']:.6f}"
                judged = (f"{judge['right_a']} / {judge['right_b']} / {judge['neither']}; "
                          f"{robust_judge['right_a']} / {robust_judge['right_b']} / {robust_judge['neither']}")
            data.append(row)
            t.row("Mrays/s, tests per ray", label, f"{kind} {far['rays']}", f"{near['mrays_per_s']:.2f}",
                  f"{far['mrays_per_s']:.2f}", f"{far['mrays_per_s'] / near['mrays_per_s']:.2f}x",
                  f"{near['tests_per_ray']:.2f}", f"{far['tests_per_ray']:.2f}",
                  f"{far['tests_per_ray'] / near['tests_per_ray']:.2f}x", agreement, judged, code(cmd))
    cracks = []
    for name in ["spot", "cow", "fandisk"]:
        moved = moved_model(name, OFFSET_1E4, "1e4")
        rays = rays_for(moved, "watertight", f"{name}@1e4")
        _, hits, cmd = trace(moved, rays, f"{name}@1e4.watertight", repeats=1)
        ours = run_json([PY, RAYKIT, "compare", moved, rays, hits, hits])
        cracks.append({"model": name, "rays": ours["rays"], "cracks": ours["cracks_a"]})
        t.row("misses (cracks)", f"{name} moved by 1e4", f"watertight {ours['rays']}", "-", "-", "-", "-", "-", "-",
              f"{ours['cracks_a']} cracks", "-", code(cmd))
    for label in dict.fromkeys(r["model"] for r in data):
        rows = [r for r in data if r["model"] == label]
        speed = [r["far"] / r["near"] for r in rows]
        tests = [r["far_tests"] / r["near_tests"] for r in rows]
        agree = (f", agreement with Embree at least {min(r['agreement'] for r in rows):.6f} in its fast mode and "
                 f"{min(r['robust_agreement'] for r in rows):.6f} in its robust mode (0.9999 asked)") if embree else ""
        t.notes.append(f"{label} moved by 1e5 against the origin: {min(speed):.2f}x to {max(speed):.2f}x the speed (at "
                       f"least 0.67x asked), {min(tests):.2f}x to {max(tests):.2f}x the triangle tests per ray (at "
                       f"most 1.5x asked){agree}.")
    if embree:
        ours = sum(r["ours_right"] for r in data)
        theirs = sum(r["embree_right"] for r in data)
        t.notes.append(f"Where the moved meshes' hits differ from Embree's, in either mode ({sum(r['differing'] for r in data)} "
                       f"rays), ours is the exact (f64) answer on {ours}, Embree's on {theirs}, neither on "
                       f"{sum(r['neither'] for r in data)}: an agreement below 0.9999 is Embree's fast mode missing "
                       "triangles a ray passes within a fraction of an f32 step of at 1e5, and its robust mode "
                       "reporting hits just outside them.")
    t.notes.append("fandisk is 5 units across: at 1e5 one f32 step (0.0078) is a quarter of its triangles' size, so "
                   "the file's f64 positions round to a coarser, partly degenerate mesh, and no voxel can be split "
                   "finer than a few steps; it shows where f32 coordinates end, not the octree.")
    t.notes.append(f"Cracks on watertight rays of closed meshes moved by 1e4: {sum(c['cracks'] for c in cracks)} in "
                   f"{sum(c['rays'] for c in cracks):,} rays.")
    t.data = {"rows": data, "cracks": cracks, "embree": embree}
    return t.done()


def hard_cases():
    """Table 10: the hard cases as ray files, the robust and the seed traversal against brute force."""
    t = Table("hard_cases", "10. Hard cases at the origin and far away: the seed's traversal against the robust one",
              ["measured", "set", "placed", "rays (brute force hits)", "robust: wrong / missed / extra",
               "seed: wrong / missed / extra", "robust Mrays/s", "seed Mrays/s", "command"])
    t.intro = ["The ray sets of `core/tests/octree_hard_cases.rs` written as raykit ray files by "
               "`core/examples/hard_rays.rs` (axis-parallel rays on fandisk, rays in and grazing a 16 x 16 grid, "
               "rays on the split planes, edges and corners of spot's octree), at the origin and with mesh and rays "
               "moved by (37037.034, -70370.367, 103703.673) in f64; `traversal_bench --rays-file` traces each one "
               "way per traversal on one thread, with the tests' octree (leaf threshold 4, depth 12), against brute "
               "force: \"wrong\" another triangle or `t`, \"missed\" no hit where brute force has one, \"extra\" a "
               "hit where it has none."]
    folder = os.path.join(OUT, "hard")
    run([os.path.join(EXAMPLES, "hard_rays"), folder])
    data = []
    for name in ["axis", "grazing", "split"]:
        for place in ["origin", "far"]:
            stem = os.path.join(folder, f"{name}-{place}")
            cmd = [os.path.join(EXAMPLES, "traversal_bench"), stem + ".obj", "--rays-file", stem + ".rays",
                   "--leaf-threshold", 4, "--max-depth", 12]
            r = run_json(cmd)
            r.update(set=name, place=place)
            data.append(r)
            t.row("rays differing from brute force", name, place, f"{r['rays']} ({r['brute_hits']})",
                  f"{r['robust_wrong']} / {r['robust_missed']} / {r['robust_extra']}",
                  f"{r['seed_wrong']} / {r['seed_missed']} / {r['seed_extra']}", f"{r['robust_mrays_per_s']:.3g}",
                  f"{r['seed_mrays_per_s']:.3g}", code(cmd))
    robust = sum(r["robust_wrong"] + r["robust_missed"] + r["robust_extra"] for r in data)
    seed = sum(r["seed_wrong"] + r["seed_missed"] + r["seed_extra"] for r in data)
    t.notes.append(f"The robust traversal differs from brute force on {robust} of these rays, the seed's on {seed}.")
    t.data = {"rows": data}
    return t.done()


def render(scene, tag):
    """`farm render` of a glass-ball scene to EXR with its statistics: the report, the image and the command."""
    image = os.path.join(FAR, f"{tag}.exr")
    stats = os.path.join(FAR, f"{tag}.json")
    cmd = [FARM, "render", scene, "-o", image, "--width", 640, "--height", 480, "--stats-json", stats]
    run(cmd)
    with open(stats) as file:
        return json.load(file), image, cmd


def far_renders():
    """Table 11: the glass ball moved by 5e4, and 4e4 from the centre of a floor 1e5 wide, against the origin."""
    t = Table("far_renders", "11. Far from the origin: the glass ball's render time and caustics",
              ["measured", "scene", "octree s", "caustic pass s", "tiles s", "total s", "total / origin's", "beams",
               "caustic triangles", "lost flux", "caustic flux in view: error", "8x8 blocks: median (largest) error",
               "command"])
    t.intro = ["The scene of issue 12: a glass icosphere (radius 0.4, 5,120 triangles, n = 1.5, Fresnel) on a diffuse "
               "floor, focusing a point light onto it, written by `bench/far_scenes.py`: at the origin over an 8-unit "
               f"floor; the whole scene moved by {OFFSET_5E4} in its OBJ and TOML files; and the same ball, light and "
               "camera 4e4 from the centre of a floor 1e5 wide. `farm render` at 640 x 480, 4 spp, all cores; the "
               "time is the octree, the caustic pass and the tiles (`octree_build_s + caustic_pass_s + render_s`). "
               "`caustic_error` compares the caustics' light in view (each render minus its `caustics = \"off\"` "
               "render) with the origin scene's: summed over the image, and per 8 x 8-pixel block (the median over "
               "blocks holding at least 1% of the brightest one's)."]
    scenes = [("at the origin", "origin", (0.0, 0.0, 0.0), (-4.0, 4.0, -4.0, 4.0)),
              ("moved by 5e4", "moved-5e4", OFFSET_5E4, (-4.0, 4.0, -4.0, 4.0)),
              ("4e4 from the centre of a 1e5 floor", "floor-1e5", (0.0, 0.0, 0.0), (-9e4, 1e4, -5e4, 5e4))]
    data = []
    reference = None
    for label, tag, offset, floor in scenes:
        on, off = glass_ball_scene(tag, offset, floor)
        report, image, cmd = render(on, tag)
        _, image_off, _ = render(off, tag + "-off")
        total = report["octree_build_s"] + report["caustic_pass_s"] + report["render_s"]
        row = {"scene": tag, "total_s": total, "octree_s": report["octree_build_s"],
               "pass_s": report["caustic_pass_s"], "render_s": report["render_s"], "beams": report["caustic_beams"],
               "caustic_triangles": report["caustic_triangles"], "lost": report["caustic_lost_fraction"]}
        if reference is None:
            reference = (image, image_off, total)
            ratio, flux, blocks = "1", "-", "-"
        else:
            error = run_json([os.path.join(EXAMPLES, "caustic_error"), reference[0], reference[1], image, image_off])
            row.update(flux_error=error["flux_error"], block_median=error["block_median_error"],
                       block_largest=error["block_largest_error"])
            ratio = f"{total / reference[2]:.2f}x"
            flux = f"{100 * error['flux_error']:+.2f}%"
            blocks = f"{100 * error['block_median_error']:.2f}% ({100 * error['block_largest_error']:.1f}%)"
        data.append(row)
        t.row("render time, caustics", label, f"{report['octree_build_s']:.3f}", f"{report['caustic_pass_s']:.3f}",
              f"{report['render_s']:.3f}", f"{total:.3f}", ratio, report["caustic_beams"], report["caustic_triangles"],
              f"{100 * report['caustic_lost_fraction']:.3f}%", flux, blocks, code(cmd))
    for row in data[1:]:
        t.notes.append(f"{row['scene']}: {row['total_s'] / data[0]['total_s']:.2f}x the origin scene's time (at most 2x "
                       f"asked); caustic flux in view {100 * row['flux_error']:+.2f}%, block median "
                       f"{100 * row['block_median']:.2f}% (3% and 5% asked).")
    t.data = {"rows": data}
    return t.done()
