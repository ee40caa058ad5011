# NATS server with JetStream for the site profile of docker/compose.yaml, built from
# Debian 12's nats-server package (2.9, the version the tests in tests/nats/ run against),
# so the site comes up on any machine that reaches a Debian mirror, without Docker Hub.
#   docker build -f docker/nats.Dockerfile -t pigstream-nats docker
FROM debian:12-slim
# The package makes the system user `nats`; the server runs as it, its store in /data.
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nats-server >/dev/null \
 && rm -rf /var/lib/apt/lists/* \
 && mkdir -p /data && chown nats:nats /data
USER nats
VOLUME /data
# clients, monitoring (HTTP)
EXPOSE 4222/tcp 8222/tcp
ENTRYPOINT ["nats-server"]
CMD ["-js", "-sd", "/data", "-m", "8222"]
