"""Table 13 of BENCHMARKS.md: `farm render` against the same command built from commit e99262e (the octree and
renderer before issue 13), in one run, interleaved.

The old commit is exported with `git archive` into bench-out/e99262e and built there once (about 4 minutes on
this machine); a later run reuses that binary, since the commit does not change.
"""
import os
import subprocess

from common import FARM, OUT, ROOT, Table, code, run
from tables_render import NEFERTITI, farm_render

BASE_COMMIT = "e99262e"
BASE_DIR = os.path.join(OUT, BASE_COMMIT)
BASE_FARM = os.path.join(BASE_DIR, "target", "release", "farm")
ROUNDS = 3


def base_farm():
    """The farm binary of the base commit, built on first use."""
    if not os.path.exists(BASE_FARM):
        os.makedirs(BASE_DIR, exist_ok=True)
        archive = subprocess.run(["git", "archive", BASE_COMMIT], cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", BASE_DIR], input=archive, check=True)
        run(["cargo", "build", "--release", "--locked", "--bin", "farm"], timeout=1800, cwd=BASE_DIR)
    return BASE_FARM


def total(report):
    """What the issue counts: the octree, the caustic pass and the tiles."""
    return report["octree_build_s"] + report["caustic_pass_s"] + report["render_s"]


def speedup():
    """Table 13: the default scene and bench/scenes/nefertiti.toml, one and two threads, best of 3 interleaved."""
    t = Table("speedup", "13. Renders against commit e99262e: the octree, the caustic pass and the tiles",
              ["measured", "scene", "threads", "e99262e: octree s, caustic pass s, tiles s", "now: octree s, caustic "
               "pass s, tiles s", "speed, now / e99262e (sum of the three)", "rays traced (e99262e, now)",
               "same image bytes", "command (now; the same with the e99262e binary)"])
    t.intro = [f"`farm render --stats-json` with the binary of this commit and with that of commit {BASE_COMMIT} "
               "(built from `git archive` in bench-out, the issue's baseline), on the same scene file, "
               f"{ROUNDS} rounds interleaved (old, new, old, new, ...), the best of each by the sum "
               "`octree_build_s + caustic_pass_s + render_s` (loading and encoding are not counted). The rays "
               "traced are compared, so a speed-up cannot come from tracing fewer."]
    old = base_farm()
    data = []
    for label, scene in [("default (Cornell box)", None), ("bench/scenes/nefertiti.toml", NEFERTITI)]:
        for threads in [1, 2]:
            flags = ["--threads", str(threads)]
            tag = "default" if scene is None else "nefertiti"
            best = {}
            for _ in range(ROUNDS):
                for name, binary in [("base", old), ("now", FARM)]:
                    png = os.path.join(OUT, "images", f"speedup-{tag}-{threads}-{name}.png")
                    report, cmd = farm_render(f"speedup-{tag}-{threads}-{name}", "-o", png, *flags, scene=scene,
                                              binary=binary)
                    if name not in best or total(report) < total(best[name][0]):
                        best[name] = (report, cmd, png)
            (base, _, base_png), (now, cmd, now_png) = best["base"], best["now"]
            with open(base_png, "rb") as a, open(now_png, "rb") as b:
                same_image = a.read() == b.read()
            ratio = total(base) / total(now)
            row = {"scene": label, "threads": threads, "base": {k: base[k] for k in
                                                                ["octree_build_s", "caustic_pass_s", "render_s",
                                                                 "rays_total"]},
                   "now": {k: now[k] for k in ["octree_build_s", "caustic_pass_s", "render_s", "rays_total"]},
                   "speed": ratio, "same_image": same_image}
            data.append(row)
            t.row("render speed", label, threads,
                  f"{base['octree_build_s']:.3f}, {base['caustic_pass_s']:.3f}, {base['render_s']:.3f}",
                  f"{now['octree_build_s']:.3f}, {now['caustic_pass_s']:.3f}, {now['render_s']:.3f}",
                  f"{ratio:.2f}x", f"{base['rays_total']:,}, {now['rays_total']:,}", "yes" if same_image else "no",
                  code(cmd))
    reached = all(r["speed"] >= 2.0 for r in data)
    t.notes.append(f"Now against e99262e: {min(r['speed'] for r in data):.2f}x to {max(r['speed'] for r in data):.2f}x "
                   "the speed. " + ("The issue's 2x is reached on every row." if reached else
                                    "**The issue's target of 2x is not reached.**"))
    same_rays = [r for r in data if r["base"]["rays_total"] == r["now"]["rays_total"]]
    t.notes.append(f"The rays traced are the same on {len(same_rays)} of {len(data)} rows; where they differ, the "
                   "renderer changed what it traces since e99262e (issue 12's offsets, which change the secondary "
                   "rays' hits), not how fast it traces them.")
    t.data = {"rows": data, "base_commit": BASE_COMMIT}
    return t.done()
