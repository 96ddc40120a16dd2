# The coordinator image: nothing but static binaries on an empty root, so it builds with no registry and no
# base image (docker/build.sh stages the context: the binaries and two empty directories).
FROM scratch
COPY farm-coordinator farm /
# The data dir (a volume in docker-compose.yml) and a temp dir; scratch has no directories at all. The
# volume starts as a copy of the image's /data, so it is owned by the unprivileged user below.
COPY --chown=65534:65534 empty/ /data/
COPY tmp/ /tmp/
# nobody:nogroup by number: there is no /etc/passwd to look a name up in.
USER 65534:65534
# The coordinator's --data-dir. It refuses to listen on 0.0.0.0 without FARM_TOKEN (or --token-file).
ENV FARM_DATA_DIR=/data
EXPOSE 50051
# Exec form, no shell: the health check is the coordinator's own, over the standard gRPC health service.
HEALTHCHECK --interval=3s --timeout=6s --retries=3 CMD ["/farm-coordinator", "healthcheck", "http://127.0.0.1:50051"]
# Exec form: the coordinator is PID 1 and gets docker's SIGTERM itself.
ENTRYPOINT ["/farm-coordinator"]
CMD ["--listen", "0.0.0.0:50051"]
