#!/usr/bin/env bash
# Builds the images tilefarm/coordinator and tilefarm/worker with no registry access: static binaries built here
# by cargo, copied onto an empty (FROM scratch) root. Usage: docker/build.sh [TAG] (default: latest).
#
# The static build has its own target dir (target/static), so it never invalidates the normal release build in
# target/release. `--target` is required even though it names the host: without it RUSTFLAGS would apply to
# proc-macro crates too, and those cannot be linked statically.
set -euo pipefail
cd "$(dirname "$0")/.."
tag=${1:-latest}
triple=x86_64-unknown-linux-gnu
RUSTFLAGS="-C target-feature=+crt-static" CARGO_TARGET_DIR=target/static \
    cargo build --release --locked --target "$triple" -p farm-coordinator -p farm-worker -p farm-cli
bin=target/static/$triple/release

# The build context holds only what the image gets: a few binaries (not the source tree or target/).
stage=target/docker-context
rm -rf "$stage"
for image in coordinator worker; do
    mkdir -p "$stage/$image/empty" "$stage/$image/tmp"
    chmod 1777 "$stage/$image/tmp"
    cp "docker/$image.Dockerfile" "$stage/$image/Dockerfile"
done
stage_binary() { # NAME IMAGE
    if readelf --program-headers "$bin/$1" | grep -q INTERP; then
        echo "docker/build.sh: $bin/$1 is dynamically linked; a FROM scratch image cannot run it" >&2
        exit 1
    fi
    # The release profile keeps line tables for profiling; the image does not need them.
    strip --strip-debug -o "$stage/$2/$1" "$bin/$1"
}
stage_binary farm-coordinator coordinator
stage_binary farm coordinator
stage_binary farm-worker worker

version=$(sed -n 's/^version = "\(.*\)"/\1/p' Cargo.toml | head -n 1)
for image in coordinator worker; do
    docker build --quiet --label "org.opencontainers.image.version=$version" -t "tilefarm/$image:$tag" \
        "$stage/$image" >/dev/null
    echo "built tilefarm/$image:$tag ($(docker image inspect --format '{{.Size}}' "tilefarm/$image:$tag") bytes)"
done
