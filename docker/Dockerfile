# pigstream-server image. Build stage on debian:12 with the same scripts CI runs
# (scripts/deps.sh, scripts/build.sh); run stage on debian:12-slim as a non-root user.
#   docker build -f docker/Dockerfile -t pigstream .
FROM debian:12 AS build
WORKDIR /src
COPY scripts/deps.sh scripts/deps.sh
RUN ./scripts/deps.sh build
COPY . .
RUN ./scripts/build.sh build -DPIGSTREAM_BUILD_TESTS=OFF -- pigstream-server pigstream-replay pigstream-record pigstream-process

FROM debian:12-slim
COPY scripts/deps.sh /tmp/deps.sh
RUN /tmp/deps.sh runtime && rm -rf /var/lib/apt/lists/* /tmp/deps.sh \
 && useradd --system --uid 10001 --home-dir /var/lib/pigstream --create-home pigstream
COPY --from=build /src/build/bin/pigstream-server /src/build/bin/pigstream-replay \
     /src/build/bin/pigstream-record /src/build/bin/pigstream-process /usr/local/bin/
USER pigstream
VOLUME /var/lib/pigstream
# ingest UDP, ingest TCP, subscribers TCP, HTTP (display, /ws, /api, /health, /metrics)
EXPOSE 9870/udp 9871/tcp 9872/tcp 9873/tcp
# Inside a container the server must listen on every interface; who reaches it is decided by
# the ports published (docker/compose.yaml publishes them on the host's 127.0.0.1 only), so
# the image waives the token that a non-loopback bind otherwise requires (docs/security.md).
# Publishing on the network: add --token-file FILE (a mounted secret) to the command.
ENTRYPOINT ["pigstream-server", "--bind", "0.0.0.0", "--allow-no-token", "true", "--state-dir", "/var/lib/pigstream"]
