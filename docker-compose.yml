# tilefarm in containers: one coordinator and two workers on a private network (README: "Running the farm in
# containers"). Build the images first with docker/build.sh; nothing here is pulled from a registry.
#
# No `version:` key: this is a Compose Specification file, read by `docker compose` (v2) and by
# docker-compose 1.27 and later (Debian's 1.29.2 among them), which is what `condition: service_healthy` needs.
#
# Settings from the environment (or a .env file beside this one):
#   FARM_TOKEN             the shared token. The default below is for a farm on your own machine only: anyone
#                          who knows it can use the farm, so set your own before the port is reachable by others.
#   FARM_PORT              the host port the coordinator is published on, on 127.0.0.1 only (default 50051).
#   FARM_WEB_PORT          the host port of the web monitor, on 127.0.0.1 only (default 8080): open
#                          http://127.0.0.1:8080/ and give it FARM_TOKEN.
#   FARM_LEASE_TIMEOUT_MS  how long a silent worker keeps its tiles (default 10000; the compose test uses less).

x-worker: &worker
  image: tilefarm/worker:latest
  environment:
    FARM_COORDINATOR: http://coordinator:50051
    FARM_TOKEN: ${FARM_TOKEN:-local-dev-token}
    # The health service, on the container's own loopback: only the health check below talks to it.
    FARM_WORKER_HEALTH_LISTEN: 127.0.0.1:50052
  networks: [farm]
  depends_on:
    coordinator:
      condition: service_healthy
  # Exec form: the image has no shell. Healthy while the worker is joined to the coordinator.
  healthcheck:
    test: ["CMD", "/farm-worker", "healthcheck", "http://127.0.0.1:50052"]
    interval: 3s
    timeout: 6s
    retries: 3
  restart: on-failure
  stop_signal: SIGTERM
  # On SIGTERM a worker hands back its leases and exits 0 at once.
  stop_grace_period: 10s

services:
  coordinator:
    image: tilefarm/coordinator:latest
    # The web monitor listens on every interface inside the container, and is published on the host's loopback
    # only (below); its API needs the token, as the gRPC port does.
    command: ["--listen", "0.0.0.0:50051", "--web-listen", "0.0.0.0:8080",
              "--lease-timeout-ms", "${FARM_LEASE_TIMEOUT_MS:-10000}"]
    environment:
      FARM_TOKEN: ${FARM_TOKEN:-local-dev-token}
      # The volume below: jobs, scenes and finished tiles survive a restart (the coordinator's --data-dir).
      FARM_DATA_DIR: /data
    ports:
      - "127.0.0.1:${FARM_PORT:-50051}:50051"
      - "127.0.0.1:${FARM_WEB_PORT:-8080}:8080"
    volumes:
      - coordinator-data:/data
    networks: [farm]
    # Exec form: the image has no shell. The health service answers without the token.
    healthcheck:
      test: ["CMD", "/farm-coordinator", "healthcheck", "http://127.0.0.1:50051"]
      interval: 3s
      timeout: 6s
      retries: 3
    restart: on-failure
    stop_signal: SIGTERM
    # On SIGTERM it stops taking work and exits 0 (with a data dir, once what is in flight is committed: 10 s
    # at most).
    stop_grace_period: 15s

  worker-1:
    <<: *worker
    command: ["--name", "worker-1"]

  worker-2:
    <<: *worker
    command: ["--name", "worker-2"]

networks:
  farm: {}

volumes:
  coordinator-data: {}
