# The worker image: the static worker binary on an empty root (see coordinator.Dockerfile).
FROM scratch
COPY farm-worker /
COPY tmp/ /tmp/
USER 65534:65534
# Exec form: the worker is PID 1 and gets docker's SIGTERM itself.
ENTRYPOINT ["/farm-worker"]
CMD ["--coordinator", "http://coordinator:50051"]
