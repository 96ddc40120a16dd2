#!/usr/bin/env python3
"""A standard gRPC client against a real coordinator (issue 6): Python's grpcio, with stubs that grpcio-tools
generates from proto/farm.proto on the spot, lists the coordinator's services by server reflection, submits the
default scene's files with the farm's token, watches the job to the end, fetches the PNG and checks it is byte
for byte the one `farm render` writes.

Usage: tests/grpcio/submit.py [BIN_DIR]   (BIN_DIR holds farm, farm-coordinator and farm-worker; default
target/debug). Needs `pip install grpcio grpcio-tools grpcio-reflection`; .ci/run installs them in a venv.
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import grpc
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase
from grpc_tools import protoc

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "core" / "assets" / "default-scene"
SETTINGS = {"width": 160, "height": 120, "spp": 1}
TOKEN = "grpcio-test-token"
CHUNK = 1 << 20


def generate(out):
    """farm_pb2 and farm_pb2_grpc from proto/farm.proto, by grpcio-tools' protoc."""
    out.mkdir(parents=True, exist_ok=True)
    args = ["protoc", f"-I{ROOT / 'proto'}", f"--python_out={out}", f"--grpc_python_out={out}", "farm.proto"]
    if protoc.main(args) != 0:
        sys.exit("grpcio test: protoc could not compile proto/farm.proto")
    sys.path.insert(0, str(out))


def start(bins, work):
    """A coordinator with a token on a free loopback port, and one worker; returns them and the address."""
    coordinator = subprocess.Popen(
        [bins / "farm-coordinator", "--listen", "127.0.0.1:0", "--token", TOKEN],
        stdout=subprocess.PIPE, stderr=open(work / "coordinator.log", "w"), text=True)
    line = coordinator.stdout.readline().strip()
    prefix = "farm-coordinator listening on "
    if not line.startswith(prefix):
        coordinator.kill()
        sys.exit(f"grpcio test: the coordinator printed {line!r}")
    address = line[len(prefix):]
    worker = subprocess.Popen(
        [bins / "farm-worker", "--coordinator", f"http://{address}", "--token", TOKEN, "--threads", "2"],
        stdout=subprocess.DEVNULL, stderr=open(work / "worker.log", "w"))
    return coordinator, worker, address


def submit_requests(pb):
    """The Submit stream: the spec listing every file, then each file's bytes in order."""
    files = sorted(path for path in SCENE.iterdir() if path.suffix in (".toml", ".obj", ".mtl"))
    entries = [pb.FileEntry(name=path.name, size=path.stat().st_size) for path in files]
    yield pb.SubmitRequest(spec=pb.JobSpec(scene_name="scene.toml", files=entries, label="grpcio", **SETTINGS))
    for index, path in enumerate(files):
        data = path.read_bytes()
        for offset in range(0, len(data), CHUNK):
            yield pb.SubmitRequest(chunk=pb.FileChunk(file=index, data=data[offset:offset + CHUNK]))


def main():
    bins = Path(sys.argv[1] if len(sys.argv) > 1 else ROOT / "target" / "debug").resolve()
    with tempfile.TemporaryDirectory(prefix="tilefarm-grpcio-") as tmp:
        work = Path(tmp)
        generate(work / "stubs")
        import farm_pb2 as pb
        import farm_pb2_grpc as rpc

        coordinator, worker, address = start(bins, work)
        try:
            channel = grpc.insecure_channel(address)
            services = ProtoReflectionDescriptorDatabase(channel).get_services()
            print("grpcio test: reflection lists", ", ".join(services))
            for wanted in ("tilefarm.v1.Farm", "tilefarm.v1.Worker", "grpc.health.v1.Health"):
                assert wanted in services, f"reflection does not list {wanted}: {services}"

            farm = rpc.FarmStub(channel)
            try:
                farm.ListJobs(pb.ListJobsRequest(), timeout=10)
                raise AssertionError("ListJobs without the token was answered")
            except grpc.RpcError as error:
                assert error.code() == grpc.StatusCode.UNAUTHENTICATED, error

            auth = [("authorization", f"Bearer {TOKEN}")]
            job = farm.Submit(submit_requests(pb), metadata=auth, timeout=60).job_id
            last = None
            for status in farm.Watch(pb.WatchRequest(job_id=job), metadata=auth, timeout=300):
                last = status
                if status.state in (pb.JOB_STATE_DONE, pb.JOB_STATE_FAILED, pb.JOB_STATE_CANCELLED):
                    break
            assert last is not None and last.state == pb.JOB_STATE_DONE, f"job {job} ended as {last}"
            image = bytearray()
            for chunk in farm.Fetch(pb.FetchRequest(job_id=job), metadata=auth, timeout=60):
                assert chunk.offset == len(image), "chunks out of order"
                image += chunk.data
            assert len(image) == last.result_bytes, f"{len(image)} bytes fetched of {last.result_bytes}"

            reference = work / "reference.png"
            flags = [f"--{key}={value}" for key, value in SETTINGS.items()]
            subprocess.run([bins / "farm", "render", SCENE / "scene.toml", "-o", reference, *flags],
                           check=True, capture_output=True)
            assert bytes(image) == reference.read_bytes(), "the grpcio job's PNG differs from farm render's"
            print(f"grpcio test: job {job} submitted, watched and fetched with grpcio: {len(image)} bytes, "
                  "identical to farm render's")
        finally:
            for process in (worker, coordinator):
                process.terminate()
                try:
                    process.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    process.kill()


if __name__ == "__main__":
    main()
