# docker compose -f docker/compose.yaml up --build
services:
  pigstream:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "9870:9870/udp"
      - "9871:9871"
      - "9872:9872"
      - "9873:9873"
    volumes:
      - pigstream-state:/var/lib/pigstream
    restart: unless-stopped
volumes:
  pigstream-state: {}
