# The worker image: the static worker binary on an empty root (see coordinator.Dockerfile).
FROM scratch
COPY farm-worker /
COPY tmp/ /tmp/
USER 65534:65534
# The health service on the container's loopback, for the health check below; the worker reads FARM_TOKEN.
ENV FARM_WORKER_HEALTH_LISTEN=127.0.0.1:50052
# Exec form, no shell: healthy while the worker is joined to its coordinator.
HEALTHCHECK --interval=3s --timeout=6s --retries=3 CMD ["/farm-worker", "healthcheck", "http://127.0.0.1:50052"]
# Exec form: the worker is PID 1 and gets docker's SIGTERM itself.
ENTRYPOINT ["/farm-worker"]
CMD ["--coordinator", "http://coordinator:50051"]
