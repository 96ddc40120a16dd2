#!/usr/bin/env python3
"""The farm's benchmarks (the farm section of BENCHMARKS.md, issue 5), on this machine, against release builds:

  throughput  two workers of one thread each against `farm render --threads 2`, default scene at 1920x1080, at
              several tile sizes: the rendering time of each (first tile to last, no preparing, no encoding),
              the farm's throughput as a fraction of the local render's, and the farm's overhead per tile
  capacity    examples/farm_capacity: simulated workers against a real coordinator, tiles/s and CPU per tile
  shipping    a 1.1-million-triangle scene (bench/farm-scenes/bunnies.toml): blob size, prepare time, and a
              worker's time from its first request to ready-to-trace

Build first:  cargo build --release -p farm-cli -p farm-coordinator -p farm-worker --bins --examples
Run:          python3 bench/farm.py [--only throughput|capacity|shipping] [--rounds N] [--prefetch K]
                                [--tiles 8,16,32,64]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RELEASE = os.path.join(ROOT, "target", "release")


def binary(name):
    return os.path.join(RELEASE, name)


class Farm:
    """A release coordinator on an ephemeral port and `workers` workers of `threads` threads."""

    def __init__(self, directory, workers, threads, extra=(), worker_extra=()):
        self.directory = directory
        self.log = open(os.path.join(directory, "coordinator.log"), "w")
        self.coordinator = subprocess.Popen(
            [binary("farm-coordinator"), "--listen", "127.0.0.1:0", *extra],
            stdout=subprocess.PIPE, stderr=self.log, text=True)
        line = self.coordinator.stdout.readline()
        self.url = "http://" + line.strip().rsplit(" ", 1)[-1]
        self.env = dict(os.environ, FARM_COORDINATOR=self.url, NO_COLOR="1")
        self.workers = []
        for index in range(workers):
            log = open(os.path.join(directory, f"worker-{index}.log"), "w")
            self.workers.append(subprocess.Popen(
                [binary("farm-worker"), "--threads", str(threads), "--name", f"bench-{index}", *worker_extra],
                env=self.env, stdout=subprocess.DEVNULL, stderr=log))
        time.sleep(0.5)

    def farm(self, *args):
        return subprocess.run([binary("farm"), *args], env=self.env, capture_output=True, text=True, check=True)

    def close(self):
        for process in self.workers + [self.coordinator]:
            process.kill()
            process.wait()
        self.log.close()


def throughput(rounds, prefetch, tiles_list):
    size = ["--width", "1920", "--height", "1080"]
    print(f"Worker prefetch {prefetch}.\n")
    print("| tile px | tiles | farm render --threads 2: render s | farm, 2 workers x 1 thread: render s | "
          "farm / local throughput | farm overhead per tile (thread-ms) | PNG identical |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as directory:
        farm = Farm(directory, workers=2, threads=1, worker_extra=["--prefetch", str(prefetch)])
        try:
            for tile in tiles_list:
                local_best, farm_best, identical, tiles = None, None, True, 0
                for _ in range(rounds):
                    local_png = os.path.join(directory, "local.png")
                    stats = os.path.join(directory, "stats.json")
                    subprocess.run([binary("farm"), "render", "-o", local_png, *size, "--threads", "2",
                                    "--tile", str(tile), "--stats-json", stats], check=True, capture_output=True)
                    with open(stats) as file:
                        local_s = json.load(file)["render_s"]
                    farm_png = os.path.join(directory, "farm.png")
                    summary = farm.farm("submit", "-o", farm_png, *size, "--tile", str(tile)).stdout
                    farm_s = float(re.search(r"rendered in ([0-9.]+) s", summary).group(1))
                    tiles = int(re.search(r"spp, ([0-9]+) tiles", summary).group(1))
                    with open(local_png, "rb") as a, open(farm_png, "rb") as b:
                        identical &= a.read() == b.read()
                    local_best = local_s if local_best is None else min(local_best, local_s)
                    farm_best = farm_s if farm_best is None else min(farm_best, farm_s)
                overhead_ms = (farm_best - local_best) * 2 / tiles * 1e3
                print(f"| {tile} | {tiles} | {local_best:.3f} | {farm_best:.3f} | {local_best / farm_best:.3f}x | "
                      f"{overhead_ms:.3f} | {'yes' if identical else 'NO'} |", flush=True)
        finally:
            farm.close()


def capacity():
    example = os.path.join(RELEASE, "examples", "farm_capacity")
    for workers, prefetch, tile, image in [(200, 1, 8, 16384), (200, 4, 8, 16384), (200, 8, 8, 16384),
                                           (500, 4, 8, 16384), (200, 4, 32, 32768)]:
        result = subprocess.run([example, "--workers", str(workers), "--prefetch", str(prefetch), "--tile",
                                 str(tile), "--size", str(image), "--seconds", "10"],
                                capture_output=True, text=True, check=True)
        print(result.stdout.strip().splitlines()[-1], flush=True)


def field(line, name):
    return float(re.search(name + r"=([0-9.e+-]+)", line).group(1))


def shipping():
    scene = os.path.join(ROOT, "bench", "farm-scenes", "bunnies.toml")
    with tempfile.TemporaryDirectory() as directory:
        farm = Farm(directory, workers=0, threads=2)
        try:
            # The scene names ../shared's models beside the repository: the upload root is the folder of both.
            root = os.path.dirname(ROOT)
            farm.farm("submit", scene, "--root", root, "--detach", "--width", "64", "--height", "48")
            with open(os.path.join(directory, "coordinator.log")) as file:
                prepared = next(line for line in file if "scene prepared" in line)
            log = open(os.path.join(directory, "worker.log"), "w")
            worker = subprocess.Popen([binary("farm-worker"), "--threads", "2"], env=farm.env,
                                      stdout=subprocess.DEVNULL, stderr=log)
            farm.workers.append(worker)
            deadline = time.time() + 120
            ready = None
            while ready is None and time.time() < deadline:
                time.sleep(0.2)
                with open(os.path.join(directory, "worker.log")) as file:
                    ready = next((line for line in file if "scene ready" in line), None)
            rss = {}
            for name, process in [("coordinator", farm.coordinator), ("worker", worker)]:
                with open(f"/proc/{process.pid}/status") as file:
                    rss[name] = next(int(line.split()[1]) for line in file if line.startswith("VmHWM")) / 1024
        finally:
            farm.close()
    print("| triangles | blob MB | coordinator: load s | prepare s | serialize s | worker: download s | MB/s | "
          "decode s | first request to ready s | peak RSS coordinator / worker MB |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    print(f"| {int(field(prepared, 'triangles'))} | {field(prepared, 'blob_bytes') / 1e6:.1f} | "
          f"{field(prepared, 'load_s'):.3f} | {field(prepared, 'prepare_s'):.3f} | {field(prepared, 'serialize_s'):.3f} | "
          f"{field(ready, 'download_s'):.3f} | {field(ready, 'download_mb_per_s'):.0f} | {field(ready, 'decode_s'):.3f} | "
          f"{field(ready, 'ready_s'):.3f} | {rss['coordinator']:.0f} / {rss['worker']:.0f} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", choices=["throughput", "capacity", "shipping"])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--prefetch", type=int, default=4, help="the workers' --prefetch for throughput")
    parser.add_argument("--tiles", default="8,16,32,64", help="tile sizes for throughput")
    args = parser.parse_args()
    for name in ["throughput", "capacity", "shipping"]:
        if args.only in (None, name):
            print(f"\n### {name}\n", flush=True)
            if name == "throughput":
                throughput(args.rounds, args.prefetch, [int(tile) for tile in args.tiles.split(",")])
            else:
                globals()[name]()


if __name__ == "__main__":
    sys.exit(main())
