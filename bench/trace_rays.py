#!/usr/bin/env python3
"""Measures `farm trace-rays` against Intel Embree 4 (../shared/peers/raykit.py) on the same rays, one thread,
in one run, and prints the BENCHMARKS.md tables (markdown) on stdout.

Usage: bench/trace_rays.py [--out DIR] [--quick]
Needs: `cargo build --release --bin farm`, and the peer's venv (`python3 -m venv .peers &&
.peers/bin/pip install embreex numpy`). Ray files are made once in DIR (default bench-out/) and reused.
"""
import argparse, json, os, subprocess, sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared")
MODELS = os.path.join(SHARED, "scenes", "models")
RAYKIT = os.path.join(SHARED, "peers", "raykit.py")
PY = os.path.join(ROOT, ".peers", "bin", "python")
FARM = os.path.join(ROOT, "target", "release", "farm")


def run_json(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def rays(out, model, kind):
    path = os.path.join(out, f"{model}.{kind}.rays")
    if not os.path.exists(path):
        run_json([PY, RAYKIT, "make-rays", os.path.join(MODELS, model + ".obj"), path, "--kind", kind])
    return path


def farm(out, model, ray_file, tag, *flags):
    hits = os.path.join(out, f"{os.path.basename(ray_file)}.{tag}.hits")
    report = run_json([FARM, "trace-rays", os.path.join(MODELS, model + ".obj"), ray_file, hits, "--threads", "1", *flags])
    return report, hits


def embree(out, model, ray_file, robust):
    tag = "embree-robust" if robust else "embree"
    hits = os.path.join(out, f"{os.path.basename(ray_file)}.{tag}.hits")
    cmd = [PY, RAYKIT, "trace", os.path.join(MODELS, model + ".obj"), ray_file, hits] + (["--robust"] if robust else [])
    return run_json(cmd), hits


def compare(model, ray_file, a, b):
    return run_json([PY, RAYKIT, "compare", os.path.join(MODELS, model + ".obj"), ray_file, a, b])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=os.path.join(ROOT, "bench-out"))
    p.add_argument("--only", choices=["speed", "params", "agreement"], help="run one part")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    if a.only in (None, "speed"):
        speed_and_cracks(a)
    if a.only in (None, "params"):
        octree_parameters(a)
    if a.only in (None, "agreement"):
        agreement(a)


def agreement(a):
    print("\n### Agreement with Embree 4 (fast mode) on every shared model, tilefarm's defaults\n")
    print("| model | kind | rays | agree_frac | tilefarm miss, Embree hit | tilefarm hit, Embree miss |")
    print("|---|---|---|---|---|---|")
    for model in ["stanford-bunny", "nefertiti", "fandisk", "teapot", "spot", "cow", "suzanne"]:
        for kind in ["primary", "random"]:
            r = rays(a.out, model, kind)
            _, ours = farm(a.out, model, r, "robust")
            _, fast = embree(a.out, model, r, False)
            c = compare(model, r, ours, fast)
            print(f"| {model} | {kind} | {c['rays']} | {c['agree_frac']:.6f} | {c['a_miss_b_hit']} | {c['a_hit_b_miss']} |")
            sys.stdout.flush()


def octree_parameters(a):
    print("\n### Octree parameters (stanford-bunny, one thread, robust traversal, watertight test)\n")
    print("| leaf threshold | max depth | build s | nodes | references | memory MB | primary Mrays/s | random Mrays/s |")
    print("|---|---|---|---|---|---|---|---|")
    model = "stanford-bunny"
    primary, random = rays(a.out, model, "primary"), rays(a.out, model, "random")
    for threshold in [4, 8, 16, 32]:
        for depth in [8, 10, 12]:
            flags = ["--leaf-threshold", str(threshold), "--max-depth", str(depth)]
            p, _ = farm(a.out, model, primary, "params", *flags)
            r, _ = farm(a.out, model, random, "params", *flags)
            print(f"| {threshold} | {depth} | {p['build_s']:.3f} | {p['octree_nodes']} | {p['octree_references']} | "
                  f"{p['octree_memory_bytes'] / 1e6:.1f} | {p['mrays_per_s']:.2f} | {r['mrays_per_s']:.2f} |")
            sys.stdout.flush()


def speed_and_cracks(a):

    print("### Speed, one thread, against Embree 4 on the same rays\n")
    print("| model | rays | tilefarm Mrays/s (robust, watertight) | Embree fast Mrays/s | ratio | seed traversal Mrays/s | Glassner test Mrays/s | agreement with Embree |")
    print("|---|---|---|---|---|---|---|---|")
    for model in ["stanford-bunny", "nefertiti"]:
        for kind in ["primary", "random"]:
            r = rays(a.out, model, kind)
            ours, ours_hits = farm(a.out, model, r, "robust")
            seed, _ = farm(a.out, model, r, "seed", "--traversal", "seed")
            glass, _ = farm(a.out, model, r, "glassner", "--test", "glassner")
            fast, fast_hits = embree(a.out, model, r, False)
            agree = compare(model, r, ours_hits, fast_hits)
            print(f"| {model} | {kind} {ours['rays']} | {ours['mrays_per_s']:.2f} | {fast['mrays_per_s']:.2f} | "
                  f"{ours['mrays_per_s'] / fast['mrays_per_s']:.2f}x | {seed['mrays_per_s']:.2f} | {glass['mrays_per_s']:.2f} | "
                  f"{agree['agree_frac']:.6f} |")
            sys.stdout.flush()

    print("\n### Watertightness: misses (cracks) per 10^6 rays aimed from inside at edges and vertices\n")
    print("| model | tilefarm watertight | tilefarm Glassner (seed) | Embree robust | Embree fast |")
    print("|---|---|---|---|---|")
    for model in ["nefertiti", "fandisk", "spot", "cow"]:
        r = rays(a.out, model, "watertight")
        _, wt = farm(a.out, model, r, "robust")
        _, gl = farm(a.out, model, r, "glassner", "--test", "glassner")
        _, er = embree(a.out, model, r, True)
        _, ef = embree(a.out, model, r, False)
        c1 = compare(model, r, wt, gl)
        c2 = compare(model, r, er, ef)
        print(f"| {model} | {c1['cracks_a']} | {c1['cracks_b']} | {c2['cracks_a']} | {c2['cracks_b']} |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
