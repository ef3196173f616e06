# A seam-server and the load client against it.
#   docker compose -f docker/compose.yaml up --build
# Not run here (no Docker engine on the project's machines); mirrors the test commands.
services:
  server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: seam-server:cpu
    ports: ["50051:50051", "9464:9464"]
    healthcheck:
      test: ["CMD", "seam-cli", "health", "--target", "127.0.0.1:50051"]
      interval: 10s
      start_period: 60s
  client:
    image: seam-server:cpu
    depends_on:
      server:
        condition: service_healthy
    entrypoint: ["seam-cli"]
    command: ["metadata", "--target", "server:50051"]
