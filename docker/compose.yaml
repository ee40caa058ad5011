# docker compose -f docker/compose.yaml up --build
#   one pigstream server, as before (service `pigstream`).
# docker compose -f docker/compose.yaml --profile site up --build
#   a NATS site (docs/scaling.md): NATS with JetStream and two pigstream servers sharing
#   it; bridges publish marker frames to pigstream.<subject>.markers on port 4222, each
#   subject is served by one of the two, and the other takes it over when it dies.
#   docker/site_check.sh brings it up and measures that takeover (manual, not in CI).
# Every image builds from Debian 12 packages only (docker/Dockerfile, docker/nats.Dockerfile).
# tests/nats/compose_test.cpp runs the commands below natively: keep each `command:` a
# ["...", ...] sequence of quoted strings (over one line or more).
# Every port is published on the host's 127.0.0.1 only: the image runs without a token
# (docker/Dockerfile). To publish on the network, drop the 127.0.0.1: prefixes and give each
# pigstream service --token-file (a mounted secret); see docs/security.md.
services:
  pigstream:
    image: pigstream
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "127.0.0.1:9870:9870/udp"
      - "127.0.0.1:9871:9871"
      - "127.0.0.1:9872:9872"
      - "127.0.0.1:9873:9873"
    volumes:
      - pigstream-state:/var/lib/pigstream
    restart: unless-stopped

  nats:
    profiles: [site]
    # Debian 12's nats-server (2.9, as the tests use), built here: no Docker Hub image needed.
    image: pigstream-nats
    build:
      context: .
      dockerfile: nats.Dockerfile
    command: ["-js", "-sd", "/data", "-m", "8222"]
    ports:
      - "127.0.0.1:4222:4222"
      - "127.0.0.1:8222:8222"
    volumes:
      - nats-data:/data
    restart: unless-stopped

  pigstream-a:
    profiles: [site]
    image: pigstream
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["--nats", "nats://nats:4222", "--nats-id", "pigstream-a", "--nats-record", "on",
              "--nats-record-max-age-s", "86400"]
    depends_on: [nats]
    ports:
      - "127.0.0.1:9972:9872"
      - "127.0.0.1:9973:9873"
    volumes:
      - pigstream-a-state:/var/lib/pigstream
    restart: unless-stopped

  pigstream-b:
    profiles: [site]
    image: pigstream
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["--nats", "nats://nats:4222", "--nats-id", "pigstream-b", "--nats-record", "on",
              "--nats-record-max-age-s", "86400"]
    depends_on: [nats]
    ports:
      - "127.0.0.1:10072:9872"
      - "127.0.0.1:10073:9873"
    volumes:
      - pigstream-b-state:/var/lib/pigstream
    restart: unless-stopped

volumes:
  pigstream-state: {}
  nats-data: {}
  pigstream-a-state: {}
  pigstream-b-state: {}
