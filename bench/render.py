#!/usr/bin/env python3
"""Render throughput of `farm render` (BENCHMARKS.md, issue 3): rays by kind and Mrays/s for the default scene
and the 100,000-triangle scene bench/scenes/nefertiti.toml, on 1 and 2 threads, each the best of 3 runs.
max_depth 0 separates primary and shadow rays from the recursive ones.

Usage: cargo build --release --bin farm && python3 bench/render.py
"""
import json, os, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FARM = os.path.join(ROOT, "target", "release", "farm")


def render(scene, threads, extra):
    best = None
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):
            stats = os.path.join(tmp, "stats.json")
            cmd = [FARM, "render", *([scene] if scene else []), "-o", os.path.join(tmp, "out.png"),
                   "--threads", str(threads), "--stats-json", stats, *extra]
            subprocess.run(cmd, check=True, capture_output=True)
            with open(stats) as f:
                s = json.load(f)
            if best is None or s["render_s"] < best["render_s"]:
                best = s
    return best


def main():
    print("| scene | triangles | settings | threads | primary | shadow | reflected | refracted | render s | Mrays/s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    scenes = [("default (Cornell box)", None), ("nefertiti.toml", os.path.join(ROOT, "bench", "scenes", "nefertiti.toml"))]
    for name, scene in scenes:
        for label, extra in [("640x480, scene's spp and depth", []), ("640x480, max_depth 0", ["--max-depth", "0"])]:
            for threads in [1, 2]:
                s = render(scene, threads, extra)
                r = s["rays"]
                print(f"| {name} | {s['triangles']} | {label} (spp {s['spp']}) | {threads} | {r['primary']} | {r['shadow']} | "
                      f"{r['reflected']} | {r['refracted']} | {s['render_s']:.3f} | {s['mrays_per_s']:.2f} |")
                sys.stdout.flush()


if __name__ == "__main__":
    main()
