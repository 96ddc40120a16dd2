"""The PNG plots of BENCHMARKS.md, from the results bench/run.py wrote. Needs matplotlib (the peer's venv:
`python3 -m venv .peers && .peers/bin/pip install embreex numpy matplotlib`); run.py calls it as
`.peers/bin/python bench/plots.py bench-out/results.json bench/plots`.
"""
import json
import os
import sys

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

plt.rcParams.update({"font.family": "DejaVu Sans", "font.size": 11, "axes.grid": True, "grid.alpha": 0.3,
                     "savefig.dpi": 110})


def anti_aliasing(table, path):
    rows = table["rows"]
    fig, ax = plt.subplots(figsize=(7, 5))
    x = [r["render_s"] for r in rows]
    ax.loglog(x, [r["rmse"] for r in rows], "o-", label="RMSE")
    ax.loglog(x, [r["max"] for r in rows], "s--", label="largest pixel error")
    for r in rows:
        ax.annotate(f"{r['spp']} spp", (r["render_s"], r["rmse"]), textcoords="offset points", xytext=(6, -12))
    ax.set_xlabel("render time, s (2 threads)")
    ax.set_ylabel("error against 256 spp (linear radiance)")
    ax.set_title(f"Anti-aliasing, default scene at {table['width']}x{table['height']}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def caustics(table, path):
    rows = table["rows"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2))
    for ax, case in zip(axes, ["mirror", "slab"]):
        for mode, marker, colour in [("Interpolated", "o", "tab:blue"), ("Constant", "s", "tab:red")]:
            series = [r for r in rows if r["case"] == case and r["irradiance"] == mode and r["limit"] == 4]
            ax.loglog([max(r["pass_s"], 1e-4) for r in series], [100 * r["worst"] for r in series], marker=marker,
                      color=colour, linewidth=2, label=f"{mode.lower()}, limit 4" + (" (the defaults)" if mode == "Interpolated" else ""))
            for r in series:
                ax.annotate(r["mesh"], (max(r["pass_s"], 1e-4), 100 * r["worst"]), fontsize=9,
                            textcoords="offset points", xytext=(6, 4), color=colour)
            others = [r for r in rows if r["case"] == case and r["irradiance"] == mode and r["limit"] != 4]
            ax.loglog([max(r["pass_s"], 1e-4) for r in others], [100 * r["worst"] for r in others], marker=marker,
                      color=colour, linestyle="none", alpha=0.35, markersize=5,
                      label=f"{mode.lower()}, limits 2 and 6")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(f"caustic pass time, s ({table['threads']} threads)")
        ax.set_ylabel("worst relative error at the 4 check points, %")
        ax.set_title(f"Caustics: {case} (labels: mesh cells)")
        ax.legend(fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def farm(table, path):
    est = table["estimate"]
    fig, ax = plt.subplots(figsize=(7.5, 5))
    measured = [r for r in table["throughput"] if r["tile"] == 32 and r["threads"] == 1]
    ax.loglog([r["workers"] for r in measured], [r["tiles"] / r["farm_s"] for r in measured], "o", markersize=9,
              color="black", label="measured, workers of 1 thread, tile 32, spp 4", zorder=5)
    workers = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000]
    cap = est["capacity_tiles_per_s"]
    for threads, spp_factor, style in [(1, 1, "-"), (8, 1, "--"), (8, 16, "-.")]:
        demand = [w * threads * est["per_thread_tiles_per_s"] / spp_factor for w in workers]
        ax.loglog(workers, [min(d, cap) for d in demand], style,
                  label=f"estimate, workers of {threads} thread{'s' if threads > 1 else ''}, spp {4 * spp_factor}")
    ax.axhline(cap, color="grey", linewidth=1)
    ax.annotate(f"one coordinator core: {cap:,.0f} tiles/s", (1, cap), textcoords="offset points", xytext=(2, 5),
                fontsize=9, color="grey")
    ax.set_xlabel("workers\n(measured: wall time on 2 shared, busy cores; estimates: from CPU time per tile)")
    ax.set_ylabel("tiles of 32 px per second")
    ax.set_title("Farm throughput against worker count (default scene, 1920x1080)")
    ax.legend(fontsize=9, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def sampling(table, path):
    scenes = table["scenes"]
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.5 * len(scenes), 5.2))
    for ax, scene in zip(axes if len(scenes) > 1 else [axes], scenes.values()):
        rows = scene["rows"]
        grid = [r for r in rows if r["name"].startswith("grid-")]
        ax.loglog([r["render_s"] for r in grid], [r["rmse"] for r in grid], "o-", color="black", label="grid")
        for r in grid:
            ax.annotate(r["name"][len("grid-"):] + " spp", (r["render_s"], r["rmse"]), fontsize=9,
                        textcoords="offset points", xytext=(6, 4))
        adaptive = [r for r in rows if r["name"].startswith("adaptive-") and "no-object-edges" not in r["name"]]
        levels = sorted({int(r["name"].rsplit("-", 1)[1]) for r in adaptive})
        for level, colour in zip(levels, ["tab:blue", "tab:orange", "tab:green", "tab:red"]):
            series = sorted((r for r in adaptive if r["name"].endswith(f"-{level}")), key=lambda r: r["render_s"])
            ax.loglog([r["render_s"] for r in series], [r["rmse"] for r in series], "s--", color=colour,
                      label=f"adaptive, max level {level} (labels: threshold)")
            for r in series:
                ax.annotate(r["name"].split("-")[1], (r["render_s"], r["rmse"]), fontsize=8, color=colour,
                            textcoords="offset points", xytext=(5, -10))
        for pick, marker, label in [(lambda r: r.get("default"), "*", "adaptive, the defaults"),
                                    (lambda r: "no-object-edges" in r["name"], "x", "the defaults, no object edges")]:
            r = next(r for r in rows if pick(r))
            ax.loglog([r["render_s"]], [r["rmse"]], marker, color="purple", markersize=13, label=label)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("render time, s (2 threads)")
        ax.set_ylabel("RMSE against 1024 spp (linear radiance)")
        ax.set_title(f"{scene['label']} at {table['width']}x{table['height']}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def caustic_reference(table, path):
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    for ax, scene in zip(axes, ["ball", "mirror"]):
        if scene not in table:
            continue
        data = table[scene]
        ptracer, beams = data["ptracer"], data["beams"]
        ax.loglog([r["seconds"] for r in ptracer], [100 * r["error"] for r in ptracer], marker="o", color="tab:red",
                  linewidth=2, label="Mitsuba 3 ptracer (labels: spp)")
        for r in ptracer:
            ax.annotate(str(r["spp"]), (r["seconds"], 100 * r["error"]), fontsize=9, textcoords="offset points",
                        xytext=(6, 4), color="tab:red")
        ax.loglog([r["seconds"] for r in beams], [100 * r["error"] for r in beams], marker="s", color="tab:blue",
                  linewidth=2, label="tilefarm beams (labels: caustic_quality)")
        if data["depth"] != 7:
            ax.loglog([r["seconds"] for r in beams], [100 * r["error_full"] for r in beams], marker="s",
                      color="tab:blue", linestyle="dotted", alpha=0.5, label="tilefarm against max_depth 7")
        for r in beams:
            ax.annotate(str(r["level"]), (r["seconds"], 100 * r["error"]), fontsize=9, textcoords="offset points",
                        xytext=(6, -10), color="tab:blue")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("seconds, 2 threads (tilefarm: whole process; Mitsuba: render call)")
        ax.set_ylabel("median 8x8-block error, %")
        ax.set_title(f"{scene}: time against error (reference: ptracer, max_depth {data['depth']})")
        ax.legend(fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main():
    results, out = sys.argv[1], sys.argv[2]
    with open(results) as file:
        tables = json.load(file)["data"]
    os.makedirs(out, exist_ok=True)
    written = []
    for key, draw, name in [("anti_aliasing", anti_aliasing, "anti-aliasing.png"),
                            ("caustic_errors", caustics, "caustics.png"), ("farm", farm, "farm.png"),
                            ("sampling", sampling, "sampling.png"),
                            ("caustic_reference", caustic_reference, "caustic-reference.png")]:
        if key in tables:
            draw(tables[key], os.path.join(out, name))
            written.append(name)
    print(json.dumps({"plots": written}))


if __name__ == "__main__":
    main()
