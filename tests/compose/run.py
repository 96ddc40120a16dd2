#!/usr/bin/env python3
"""The compose test (issue 7): the farm of docker-compose.yml, in real containers on a real bridge network.

From a clean state it builds the images (docker/build.sh) and the host's `farm`, starts the farm, and checks:
  0. every container turns healthy; `farm jobs` without the token, or with a wrong one, is refused;
  1. `farm submit` of the default scene against the published port writes the PNG `farm render` writes;
  2. a worker killed (`docker kill`) during a job: the job completes byte-identical; restarted, it rejoins; a
     worker that crashes is restarted by docker (`restart: on-failure`) and rejoins;
  3. a worker cut off the network for longer than a lease during a job: the coordinator takes its tiles back,
     the job completes byte-identical, the worker's late results do no harm (duplicates or refused, never a
     mismatch) and it works again once reconnected;
  4. the coordinator killed mid-job and started again resumes the job from its volume: byte-identical (only
     if farm-coordinator has --data-dir, from issue 6's store; the test says when it skips this);
  5. SIGTERM (`compose stop`) stops every container cleanly (exit status 0, within the grace period);
  6. `compose down -v` leaves no container, network or volume of the project behind.
It tears the farm down whatever happens (also on SIGINT/SIGTERM), printing the containers' logs on a failure.
Usage: tests/compose/run.py (Python 3's standard library only).
"""

import os
import re
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COMPOSE_FILE = ROOT / "docker-compose.yml"
# Its own project name, so the test never touches a farm the user runs from the same checkout.
PROJECT = "tilefarm-compose-test"
NETWORK = f"{PROJECT}_farm"
FARM = ROOT / "target" / "release" / "farm"
# What docker/build.sh puts in the images.
STATIC_BIN = ROOT / "target" / "static" / "x86_64-unknown-linux-gnu" / "release"
# A job of about 19 s on two idle cores shared by two workers (8.4 s at spp 16, measured): long enough to cut a
# worker off for 8 s in the middle and still have work for it when it comes back.
SETTINGS = ["--width", "1280", "--height", "960", "--spp", "36"]
# Short leases, so the cut-off worker loses its tiles after 2 s instead of the default 10.
LEASE_TIMEOUT_MS = 2000
# The time the test may take once the binaries are built.
TEST_BUDGET_S = 600
# The coordinator's stop grace period in docker-compose.yml: a clean stop takes less.
STOP_GRACE_S = 15


class Failure(Exception):
    """A check that failed; the message says which and why."""


class TooShort(Failure):
    """The job ended before the test could interrupt it: waiting longer cannot help."""


def log(message):
    print(f"compose-test [{time.monotonic() - STARTED:6.1f} s] {message}", flush=True)


def run(args, *, check=True, env=None, timeout=600, quiet=False):
    """Runs a command and returns its stdout; a non-zero exit is a Failure carrying its stderr."""
    result = subprocess.run(
        [str(arg) for arg in args], capture_output=True, text=True, env=env, timeout=timeout, cwd=ROOT
    )
    if check and result.returncode != 0:
        raise Failure(f"`{' '.join(map(str, args))}` exited {result.returncode}: {result.stderr.strip()}")
    if not quiet and result.stderr.strip() and result.returncode != 0:
        print(result.stderr.strip(), file=sys.stderr)
    return result.stdout


def compose_command():
    """`docker compose` (v2) where the plugin exists, else the standalone `docker-compose`."""
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    return ["docker-compose"]


def free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


ENV = dict(os.environ)
ENV.update(
    FARM_TOKEN=secrets.token_hex(16),
    FARM_PORT=str(free_port()),
    FARM_LEASE_TIMEOUT_MS=str(LEASE_TIMEOUT_MS),
    COMPOSE_PROJECT_NAME=PROJECT,
)
ENV.pop("FARM_COORDINATOR", None)
URL = f"http://127.0.0.1:{ENV['FARM_PORT']}"
COMPOSE = compose_command() + ["-p", PROJECT, "-f", COMPOSE_FILE]
STARTED = time.monotonic()


def compose(*args, **kwargs):
    return run(COMPOSE + list(args), env=ENV, **kwargs)


def container(service):
    """The id of a service's container (`-a`: stopped ones too, which `docker compose ps` leaves out)."""
    ids = compose("ps", "-a", "-q", service).split()
    if len(ids) != 1:
        raise Failure(f"service {service} has {len(ids)} containers, expected 1")
    return ids[0]


def farm(*args, timeout=120):
    return run([FARM, *args, "--coordinator", URL], env=ENV, timeout=timeout)


# `farm jobs`: a table of jobs, one line a connected worker, then the counters on one line.
JOB_LINE = re.compile(r"^\s*(\d+)\s+(\w+)\s+(\d+)/(\d+)\s+(\d+)\s")
WORKER_LINE = re.compile(r"^worker (\d+) (\S+): (\d+) threads, (\d+) leases held, (\d+) tiles done$")
STATS_LINE = re.compile(
    r"^workers (\d+), .*tiles done (\d+), leases expired (\d+), duplicate results (\d+) "
    r"\(mismatches (\d+)\), results rejected (\d+)$"
)
STAT_NAMES = ["workers", "tiles_done", "leases_expired", "duplicates", "mismatches", "rejected"]


def listing():
    """`farm jobs`, parsed: {job id: (state, done, total)}, {worker: (leases held, tiles done)}, {counter: n}."""
    jobs, workers, stats = {}, {}, None
    for line in farm("jobs").splitlines():
        if match := STATS_LINE.match(line):
            stats = dict(zip(STAT_NAMES, map(int, match.groups())))
        elif match := WORKER_LINE.match(line):
            workers[match.group(2)] = (int(match.group(4)), int(match.group(5)))
        elif match := JOB_LINE.match(line):
            jobs[int(match.group(1))] = (match.group(2), int(match.group(3)), int(match.group(4)))
    if stats is None:
        raise Failure("`farm jobs` printed no counters line")
    return jobs, workers, stats


def worker_sessions():
    """`farm jobs`' workers: {name: (worker id, tiles done)}; a worker that joins again gets a new id."""
    sessions = {}
    for line in farm("jobs").splitlines():
        if match := WORKER_LINE.match(line):
            sessions[match.group(2)] = (int(match.group(1)), int(match.group(5)))
    return sessions


def wait_for(what, predicate, timeout):
    """Polls `predicate` (which may raise Failure while the farm comes up) until it returns a true value."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        try:
            value = predicate()
            if value:
                return value
        except TooShort:
            raise
        except Failure as failure:
            last = failure
        time.sleep(0.2)
    raise Failure(f"timed out after {timeout} s waiting for {what}" + (f" (last error: {last})" if last else ""))


def health(service):
    """The container's health status ("healthy", "starting", ...), or "none" if its image has no check."""
    state = run(
        ["docker", "inspect", "--format", "{{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}}",
         container(service)]
    )
    return state.strip()


def ip_address(container_id):
    return run(
        ["docker", "inspect", "--format", "{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}", container_id]
    ).strip()


def wait_healthy(services, timeout=60):
    for service in services:
        wait_for(f"{service} to be healthy", lambda: health(service) in ("healthy", "none"), timeout)
    wait_for("both workers to join", lambda: {"worker-1", "worker-2"} <= listing()[1].keys(), timeout)


def compare(path, reference, what):
    got, want = Path(path).read_bytes(), Path(reference).read_bytes()
    if got != want:
        offset = next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), min(len(got), len(want)))
        raise Failure(f"{what}: {path} ({len(got)} bytes) differs from farm render's ({len(want)} bytes) at {offset}")
    log(f"{what}: byte-identical to farm render ({len(got)} bytes)")


class Submission:
    """`farm submit` running in the background, against the published port."""

    # Every one started, so a failed test leaves none behind (farm submit waits out a coordinator that is gone).
    started = []

    def __init__(self, output):
        self.output = output
        self.stderr = open(f"{output}.stderr", "w+")
        self.process = subprocess.Popen(
            [str(FARM), "submit", "-o", str(output), *SETTINGS, "--coordinator", URL],
            env=ENV, stdout=subprocess.PIPE, stderr=self.stderr, text=True,
        )
        Submission.started.append(self.process)

    def job(self):
        """The job id, once `farm submit` has printed it."""
        self.stderr.seek(0)
        match = re.search(r"farm: job (\d+) queued", self.stderr.read())
        return int(match.group(1)) if match else None

    def wait(self, timeout=180):
        try:
            stdout, _ = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise Failure(f"farm submit did not finish within {timeout} s")
        self.stderr.seek(0)
        if self.process.returncode != 0:
            raise Failure(f"farm submit exited {self.process.returncode}: {self.stderr.read().strip()}")
        log(stdout.strip())

    def running_past(self, fraction, worker):
        """Waits until the job is running, `fraction` of its tiles are done and `worker` holds leases."""

        def ready():
            job = self.job()
            if job is None:
                return None
            jobs, workers, stats = listing()
            state, done, total = jobs.get(job, ("unknown", 0, 1))
            if state == "done":
                raise TooShort(f"job {job} finished before {worker} could be interrupted: make it longer")
            if state == "running" and done >= fraction * total and workers.get(worker, (0, 0))[0] > 0:
                return job, done, total, stats
            return None

        return wait_for(f"the job to pass {fraction:.0%} with {worker} holding tiles", ready, 60)


def leftovers():
    """What of the project is still there: containers, networks and volumes, by compose's label or name."""
    label = f"label=com.docker.compose.project={PROJECT}"
    found = []
    for kind, listing_args in [
        ("container", ["ps", "-a", "--filter", label, "--format", "{{.Names}}"]),
        ("container", ["ps", "-a", "--filter", f"name={PROJECT}", "--format", "{{.Names}}"]),
        ("network", ["network", "ls", "--filter", label, "--format", "{{.Name}}"]),
        ("network", ["network", "ls", "--filter", f"name={PROJECT}", "--format", "{{.Name}}"]),
        ("volume", ["volume", "ls", "--filter", label, "--format", "{{.Name}}"]),
        ("volume", ["volume", "ls", "--filter", f"name={PROJECT}", "--format", "{{.Name}}"]),
    ]:
        found += [f"{kind} {name}" for name in run(["docker", *listing_args]).split()]
    return sorted(set(found))


def overtime(*_):
    raise Failure(f"the compose test took longer than {TEST_BUDGET_S} s (builds not counted)")


def teardown():
    compose("down", "-v", "--remove-orphans", "--timeout", str(STOP_GRACE_S), check=False, quiet=True)


def coordinator_restart(work, reference):
    """The coordinator killed mid-job (`docker kill`: no restart policy applies) and started again."""
    resumed = Submission(work / "resumed.png")
    job, done, total, _ = resumed.running_past(0.3, "worker-1")
    coordinator = container("coordinator")
    run(["docker", "kill", coordinator])
    log(f"job {job}: killed the coordinator at {done}/{total} tiles")
    run(["docker", "start", coordinator])
    wait_healthy(["coordinator"])
    jobs, _, _ = listing()
    if job not in jobs:
        raise Failure(f"the restarted coordinator does not know job {job}: its data dir was not kept")
    kept = jobs[job][1]
    # Tiles are counted when they arrive and committed a moment later: at most the leases both workers hold
    # (2 threads + 4 prefetched each) can be counted and not yet committed.
    if kept < done - 12:
        raise Failure(f"job {job} had {done} tiles done before the coordinator was killed, {kept} after")
    log(f"coordinator restarted: job {job} resumed with {kept}/{total} tiles from its data dir")
    resumed.wait()
    compare(resumed.output, reference, "job with the coordinator killed and restarted")


def test(work):
    log(f"compose: {' '.join(compose_command())} ({run(compose_command() + ['version', '--short']).strip()})")
    log("building the host's farm and the images (docker/build.sh)")
    run(["cargo", "build", "--release", "--locked", "-p", "farm-cli", "--bin", "farm"])
    subprocess.run([ROOT / "docker" / "build.sh"], check=True, cwd=ROOT)
    log("building done; rendering the reference with farm render")
    # From here the test proper has 10 minutes (it takes about 3.5 here); then it fails and tears down.
    signal.signal(signal.SIGALRM, overtime)
    signal.alarm(TEST_BUDGET_S)
    reference = work / "reference.png"
    run([FARM, "render", "-o", reference, *SETTINGS])

    log(f"starting the farm: compose up -d (coordinator published on {URL})")
    compose("up", "-d")
    wait_healthy(["coordinator", "worker-1", "worker-2"])
    log("coordinator and both workers healthy and joined")
    for token in [None, "not-" + ENV["FARM_TOKEN"]]:
        env = {key: value for key, value in ENV.items() if key != "FARM_TOKEN"}
        if token is not None:
            env["FARM_TOKEN"] = token
        refused = subprocess.run([FARM, "jobs", "--coordinator", URL], env=env, capture_output=True, text=True)
        if refused.returncode == 0 or "unauthenticated" not in refused.stderr:
            raise Failure(f"farm jobs with token {token!r} was not refused: {refused.stderr.strip()}")
    log("farm jobs without the token, or with a wrong one: refused (unauthenticated)")

    # 1. A plain submission.
    first = Submission(work / "first.png")
    first.wait()
    compare(first.output, reference, "farm submit")

    # 2. A worker killed mid-job, then restarted.
    killed = Submission(work / "killed.png")
    job, done, total, _ = killed.running_past(0.15, "worker-1")
    run(["docker", "kill", container("worker-1")])
    log(f"job {job}: killed worker-1 at {done}/{total} tiles")
    wait_for("the coordinator to drop worker-1", lambda: "worker-1" not in listing()[1], 10)
    killed.wait()
    compare(killed.output, reference, "job with worker-1 killed")
    run(["docker", "start", container("worker-1")])
    wait_healthy(["worker-1"])
    log("worker-1 restarted and rejoined")

    # 2b. A worker that crashes (here SIGKILL from outside docker, as the OOM killer would) is started again by
    # docker itself (`restart: on-failure`; `docker kill` counts as a deliberate stop, so it is not).
    worker2 = container("worker-2")
    pid = int(run(["docker", "inspect", "--format", "{{.State.Pid}}", worker2]))
    if Path(f"/proc/{pid}/cmdline").exists() and b"farm-worker" in Path(f"/proc/{pid}/cmdline").read_bytes():
        def restarts():
            return int(run(["docker", "inspect", "--format", "{{.RestartCount}}", worker2]))

        before = restarts()
        os.kill(pid, signal.SIGKILL)
        wait_for("docker to restart the crashed worker-2", lambda: restarts() > before, 30)
        wait_healthy(["worker-2"])
        log("worker-2 crashed (SIGKILL), docker restarted it, it rejoined")
    else:
        log(f"skipped the crash of worker-2: its process ({pid}) is not visible from here (another pid namespace)")

    # 3. A worker cut off the network for longer than a lease, mid-job.
    cut = Submission(work / "cut.png")
    job, done, total, before = cut.running_past(0.15, "worker-2")
    worker2 = container("worker-2")
    address = ip_address(worker2)
    run(["docker", "network", "disconnect", NETWORK, worker2])
    log(f"job {job}: cut worker-2 ({address}) off at {done}/{total} tiles")
    # Longer than a lease, and than the 6 s in which HTTP/2 keepalive gives up a silent connection, so the
    # coordinator has dropped the worker for certain and it must join again.
    cut_off = max(2.5 * LEASE_TIMEOUT_MS / 1000, 8.0)
    time.sleep(cut_off)
    jobs, _, during = listing()
    cut_sessions = worker_sessions()
    if during["leases_expired"] <= before["leases_expired"]:
        raise Failure(f"worker-2 was cut off for {cut_off} s, but no lease expired: {during}")
    if jobs[job][0] != "running":
        raise Failure(f"job {job} was {jobs[job][0]} before worker-2 came back: make it longer")
    run(["docker", "network", "connect", "--alias", "worker-2", NETWORK, worker2])
    log(
        f"reconnected worker-2 ({ip_address(worker2)}) after {cut_off} s; "
        f"{during['leases_expired'] - before['leases_expired']} leases expired"
    )
    cut.wait()
    compare(cut.output, reference, "job with worker-2 cut off")
    # Back at work: once its old connection is given up (keepalive, or the cut outlasting it), worker-2 joins
    # again under a new worker id; with the same id it must have rendered more tiles than when it was cut off.
    jobs, workers, after = listing()

    def rejoined():
        session = worker_sessions().get("worker-2")
        if session is None:
            return None
        old = cut_sessions.get("worker-2")
        if old is None or session[0] != old[0] or session[1] > old[1]:
            return session
        return None

    session = wait_for("worker-2 to rejoin after the cut", rejoined, 60)
    if workers.get("worker-1", (0, 0))[1] == 0:
        raise Failure("the restarted worker-1 rendered no tile of the job")
    if after["mismatches"] != 0:
        raise Failure(f"a late result differed from the first: {after}")
    log(
        f"worker-2 rejoined (worker {session[0]}, {session[1]} tiles); late results: duplicates "
        f"{before['duplicates']} -> {after['duplicates']}, rejected {before['rejected']} -> {after['rejected']}, "
        "mismatches 0"
    )

    # 4. The coordinator killed mid-job and started again: it resumes the job from its volume (/data).
    if "--data-dir" not in run([STATIC_BIN / "farm-coordinator", "--help"]):
        log("SKIPPED the coordinator restart: this farm-coordinator has no --data-dir (issue 6's store)")
    else:
        coordinator_restart(work, reference)

    # 5. SIGTERM stops every container cleanly.
    stopping = time.monotonic()
    compose("stop", "--timeout", str(STOP_GRACE_S))
    took = time.monotonic() - stopping
    for service in ["coordinator", "worker-1", "worker-2"]:
        code = run(["docker", "inspect", "--format", "{{.State.ExitCode}}", container(service)]).strip()
        if code != "0":
            raise Failure(f"{service} exited {code} on SIGTERM (137: killed at the end of the grace period)")
    log(f"compose stop: every container exited 0 on SIGTERM, in {took:.1f} s")

    # 6. Nothing left behind.
    compose("down", "-v", "--timeout", str(STOP_GRACE_S))
    if left := leftovers():
        raise Failure(f"compose down -v left behind: {', '.join(left)}")
    log("compose down -v: no container, network or volume of the project left")


def main():
    # SIGTERM (a CI timeout) unwinds like Ctrl-C, so the farm is torn down either way.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    if subprocess.run(["docker", "info"], capture_output=True).returncode != 0:
        print("compose-test: no Docker engine answers (`docker info` fails); skipped")
        return 0
    ok = False
    try:
        with tempfile.TemporaryDirectory(prefix="tilefarm-compose-") as work:
            teardown()
            if left := leftovers():
                raise Failure(f"not a clean state, left from an earlier run: {', '.join(left)}")
            test(Path(work))
            ok = True
    except Failure as failure:
        print(f"compose-test: FAILED: {failure}", file=sys.stderr)
        subprocess.run(COMPOSE + ["logs", "--no-color", "--tail", "40"], env=ENV, cwd=ROOT)
    finally:
        signal.alarm(0)
        for process in Submission.started:
            if process.poll() is None:
                process.kill()
                process.wait()
        teardown()
    log("passed" if ok else "failed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
