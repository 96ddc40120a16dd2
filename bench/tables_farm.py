"""Table 7 of BENCHMARKS.md: the farm against local rendering, tile size against overhead, the coordinator's
capacity with simulated workers, and the scaling estimate to 100 and 1,000 workers from this run's per-tile
costs. Farm processes are started as bench/farm.py starts them (a coordinator on an ephemeral port, workers
dialling it).
"""
import json
import os
import re
import resource
import tempfile

from common import EXAMPLES, FARM, Table, code, run
from farm import Farm

SIZE = ["--width", "1920", "--height", "1080"]


def children_cpu():
    """CPU seconds of this process's finished children (`farm render`, `farm submit`)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def process_cpu(process):
    """CPU seconds of a running process, from /proc (the coordinator, a worker)."""
    with open(f"/proc/{process.pid}/stat") as file:
        fields = file.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def farm_cpu(farm):
    return sum(process_cpu(p) for p in farm.workers + [farm.coordinator]) + children_cpu()


def local(directory, threads, tile):
    png, stats = os.path.join(directory, "local.png"), os.path.join(directory, "local.json")
    cmd = [FARM, "render", "-o", png, *SIZE, "--threads", str(threads), "--tile", str(tile), "--stats-json", stats]
    run(cmd)
    with open(stats) as file:
        return json.load(file)["render_s"], png, cmd


def submitted(farm, directory, tile):
    png = os.path.join(directory, "farm.png")
    summary = farm.farm("submit", "-o", png, *SIZE, "--tile", str(tile)).stdout
    seconds = float(re.search(r"rendered in ([0-9.]+) s", summary).group(1))
    tiles = int(re.search(r"spp, ([0-9]+) tiles", summary).group(1))
    return seconds, tiles, png, [FARM, "submit", "-o", "farm.png", *SIZE, "--tile", str(tile)]


def same(a, b):
    with open(a, "rb") as x, open(b, "rb") as y:
        return x.read() == y.read()


def throughput(t, data):
    """Local against 1 and 2 workers at the default tile size, and the tile sweep with 2 workers."""
    with tempfile.TemporaryDirectory() as directory:
        for workers, threads, tiles_list in [(1, 1, [32]), (2, 1, [8, 16, 32, 64])]:
            farm = Farm(directory, workers=workers, threads=threads)
            try:
                submitted(farm, directory, 32)  # ships the scene to the workers, so no row pays for it
                for tile in tiles_list:
                    cpu0 = children_cpu()
                    local_s, local_png, local_cmd = local(directory, workers * threads, tile)
                    local_cpu = children_cpu() - cpu0
                    cpu0 = farm_cpu(farm)
                    farm_s, tiles, farm_png, farm_cmd = submitted(farm, directory, tile)
                    cpu = farm_cpu(farm) - cpu0
                    total_threads = workers * threads
                    overhead_ms = (farm_s - local_s) * total_threads / tiles * 1e3
                    cpu_overhead_ms = (cpu - local_cpu) / tiles * 1e3
                    tile_thread_ms = local_cpu / tiles * 1e3
                    data["throughput"].append({"workers": workers, "threads": threads, "tile": tile, "tiles": tiles,
                                               "local_s": local_s, "farm_s": farm_s, "local_cpu": local_cpu,
                                               "farm_cpu": cpu, "tile_thread_ms": tile_thread_ms,
                                               "overhead_ms": overhead_ms, "cpu_overhead_ms": cpu_overhead_ms})
                    t.row("farm against local: render s, CPU s", f"default, 1920x1080, spp 4, tile {tile} ({tiles} tiles)",
                          f"{workers} x {threads} thread", f"{local_s:.3f} (CPU {local_cpu:.2f})",
                          f"{farm_s:.3f} (CPU {cpu:.2f})", f"{local_s / farm_s:.3f}x (CPU {local_cpu / cpu:.3f}x)",
                          f"{overhead_ms:.3f} (CPU {cpu_overhead_ms:.3f})",
                          "yes" if same(local_png, farm_png) else "NO",
                          code(local_cmd) + f"; `target/release/farm-worker --threads {threads}` x {workers}; "
                          + code(farm_cmd))
            finally:
                farm.close()


CAPACITY = [(200, 1, 32, 32768), (200, 4, 32, 32768), (200, 8, 32, 32768), (500, 4, 32, 32768), (200, 4, 8, 16384)]


def capacity(t, data, seconds):
    example = os.path.join(EXAMPLES, "farm_capacity")
    for workers, prefetch, tile, size in CAPACITY:
        cmd = [example, "--workers", workers, "--prefetch", prefetch, "--tile", tile, "--size", size,
               "--seconds", seconds]
        out = run(cmd)
        line = out.strip().splitlines()[-1]
        rate = float(re.search(r"([0-9.]+) tiles/s accepted", line).group(1))
        cpu = float(re.search(r"coordinator CPU ([0-9.]+) us/tile", line).group(1))
        cores = float(re.search(r"\(([0-9.]+) cores\)", line).group(1))
        warned = "WARNING" in out
        data["capacity"].append({"workers": workers, "prefetch": prefetch, "tile": tile, "tiles_per_s": rate,
                                 "cpu_us": cpu, "cores": cores, "starved": warned})
        t.row("coordinator tiles/s, simulated workers", f"default scene at {size}x{size}, tile {tile}",
              f"{workers} simulated, {prefetch} results per call", "-", "-", f"{rate:,.0f} tiles/s",
              f"coordinator {cpu:.1f} us/tile ({cores:.2f} cores)", "ran out of tiles" if warned else "-", code(cmd))


def estimate(data):
    """The scaling estimate: demand from the measured per-tile render cost, supply from the measured coordinator
    CPU per tile at the default tile size (one core: its state is behind one lock)."""
    default = next(r for r in data["throughput"] if (r["workers"], r["threads"], r["tile"]) == (2, 1, 32))
    per_thread = 1e3 / default["tile_thread_ms"]  # tiles/s one busy thread renders at spp 4 (from local CPU)
    batched = next(r for r in data["capacity"] if (r["workers"], r["prefetch"], r["tile"]) == (200, 4, 32))
    capacity = 1e6 / batched["cpu_us"]  # tiles/s of one coordinator core
    tile_bytes = 32 * 32 * 3
    rows = []
    for workers in [1, 2, 10, 100, 1000]:
        for threads, spp_factor in [(8, 1), (8, 16)]:
            demand = workers * threads * per_thread / spp_factor
            rows.append({"workers": workers, "threads": threads, "spp": 4 * spp_factor, "demand": demand,
                         "cores": demand * batched["cpu_us"] / 1e6, "mb_per_s": demand * tile_bytes / 1e6,
                         "throughput": min(demand, capacity)})
    small = next(r for r in data["capacity"] if (r["workers"], r["prefetch"], r["tile"]) == (200, 4, 8))
    return {"per_thread_tiles_per_s": per_thread, "capacity_tiles_per_s": capacity, "cpu_us": batched["cpu_us"],
            "cpu_us_8px": small["cpu_us"], "rows": rows}


def farm_table(capacity_seconds=4):
    t = Table("farm", "7. The farm: workers against local rendering, tile size, coordinator capacity",
              ["measured", "scene, job", "workers", "farm render (local) s", "farm s", "farm / local throughput",
               "overhead per tile, thread-ms (or coordinator CPU)", "PNG identical", "command"])
    t.intro = ["Release binaries on this machine's 2 cores. Local is `farm render --threads N` with N the farm's "
               "total worker threads; farm is a `farm-coordinator` and its workers on 127.0.0.1, the job sent with "
               "`farm submit` after a first job has shipped the scene, so no row pays for shipping. \"render s\" is "
               "the rendering alone: `render_s` of `farm render`, and the coordinator's first-tile-out to last-tile-in "
               "for the farm, which still includes the per-tile sRGB conversion on the workers, the round trips and "
               "the coordinator's and workers' network threads on the same 2 cores. Overhead per tile = (farm s - "
               "local s) x threads / tiles. On a machine this loaded (other builds on the same 2 cores) wall times "
               "swing by tens of percent between runs a minute apart, so each row also gives CPU seconds: `farm "
               "render`'s whole process (its scene preparation and PNG encoding included) against the workers', "
               "the coordinator's and `farm submit`'s during the job (the scene prepared and shipped before); "
               "CPU overhead per tile = (farm CPU - local CPU) / tiles. Capacity rows: `farm_capacity` runs simulated workers (no rendering) in "
               "one process against a real coordinator process, after 2 s of warm-up; CPU from /proc."]
    data = {"throughput": [], "capacity": []}
    throughput(t, data)
    capacity(t, data, capacity_seconds)
    est = estimate(data)
    data["estimate"] = est
    t.data = data
    two = next(r for r in data["throughput"] if (r["workers"], r["threads"], r["tile"]) == (2, 1, 32))
    t.notes.append(f"At the default tile size (32) two workers of one thread reach {two['local_s'] / two['farm_s']:.2f}x "
                   f"of `farm render --threads 2` by wall time and {two['local_cpu'] / two['farm_cpu']:.2f}x by CPU "
                   "(the issue asks at least 0.9x).")
    sweep = sorted((r for r in data["throughput"] if (r["workers"], r["threads"]) == (2, 1)), key=lambda r: r["tile"])
    t.notes.append("Tile size against CPU overhead per tile with 2 workers: " + ", ".join(
        f"{r['tile']} px {r['cpu_overhead_ms']:.3f} ms ({r['local_cpu'] / r['farm_cpu']:.2f}x of local by CPU)"
        for r in sweep) + ".")
    busy = [r["cores"] for r in data["capacity"]]
    t.notes.append(f"The coordinator got {min(busy):.2f} to {max(busy):.2f} of a core during the capacity runs (the "
                   "machine's other work took the rest), so tiles/s here is what that share bought; its CPU per tile "
                   "is the load-independent figure, and 1 / (CPU per tile) is what one whole core would accept.")
    return t.done(), scaling_table(est)


def scaling_table(est):
    t = Table("scaling", "7b. The farm: scaling estimate to 100 and 1,000 workers (computed from table 7)",
              ["measured", "job", "workers x threads", "tiles/s the workers need", "coordinator cores at "
               f"{est['cpu_us']:.1f} us/tile", "samples into the coordinator MB/s", "estimated tiles/s", "from"])
    t.intro = [f"Not measured but computed from this run's figures: one worker thread renders "
               f"{est['per_thread_tiles_per_s']:.0f} tiles of 32 px per CPU second on the default scene at 1920 x 1080, "
               f"spp 4 (table 7: `farm render --threads 2 --tile 32`'s CPU over its tiles), and one coordinator core accepts "
               f"{est['capacity_tiles_per_s']:,.0f} tiles of 32 px per second at 4 results per call (table 7, 200 "
               "simulated workers). The coordinator's job state sits behind one lock, so one core is taken as its "
               "limit; 8-bit samples are 3 KB per 32-px tile. spp 64 is the same job 16 times heavier per tile."]
    t.computed = True
    for r in est["rows"]:
        t.row("estimate", f"default scene, spp {r['spp']}, tile 32", f"{r['workers']} x {r['threads']}",
              f"{r['demand']:,.0f}", f"{r['cores']:.2f}", f"{r['mb_per_s']:,.0f}", f"{r['throughput']:,.0f}",
              "table 7: tile cost x workers x threads, capped at one core's capacity")
    saturate = est["capacity_tiles_per_s"] / (8 * est["per_thread_tiles_per_s"])
    t.notes.append(f"One coordinator core keeps up with about {saturate:.0f} workers of 8 threads on this spp-4 job "
                   f"and about {16 * saturate:.0f} at spp 64. Past that, tiles must grow: table 7's capacity rows "
                   f"give {est['cpu_us_8px']:.1f} us per 8-px tile against {est['cpu_us']:.1f} us per 32-px tile, "
                   "16 times the pixels for "
                   f"{est['cpu_us'] / est['cpu_us_8px']:.1f} times the cost, so larger tiles cut the coordinator's "
                   "work per pixel; or jobs can be spread over several coordinators (the lease table and tile store "
                   "are per job, so they shard by job).")
    thousand = next(r for r in est["rows"] if (r["workers"], r["spp"]) == (1000, 4))
    t.notes.append(f"At 1,000 workers of 8 threads the spp-4 job's samples alone are {thousand['mb_per_s']:,.0f} MB/s "
                   "into one coordinator: its network is a limit as well as its CPU. Scene shipping is the other "
                   "limit at that scale (bench/long-runs.md: 419 MB for 1.1 million triangles, to every worker).")
    t.data = est
    return t.done()
