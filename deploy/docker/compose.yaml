# One coordinator and N workers on one Docker host:
#   SWEEP_TOKEN=$(openssl rand -hex 32) docker compose -f deploy/docker/compose.yaml up --scale worker=4
# The coordinator runs the grid in ./sweeps (mounted read-only) and writes ./results.
name: sweep

services:
  coordinator:
    build:
      context: ../..
      dockerfile: deploy/docker/Dockerfile
      args:
        WITH_MPI: "0"
    image: sweep:latest
    command:
      - coordinator
      - --listen=0.0.0.0:50051
      - --submit=/sweeps/quickstart.yaml
      - --out=/results/quickstart
      - --exit-when-done
    environment:
      # Listening beyond loopback requires the shared token.
      SWEEP_TOKEN: ${SWEEP_TOKEN:?set SWEEP_TOKEN to a long random string}
    volumes:
      - ../../sweeps:/sweeps:ro
      - ../../results:/results
    ports:
      - "127.0.0.1:50051:50051"
    restart: on-failure

  worker:
    image: sweep:latest
    depends_on:
      - coordinator
    command:
      - worker
      - --coordinator=http://coordinator:50051
      - --patience-s=120
    environment:
      SWEEP_TOKEN: ${SWEEP_TOKEN:?set SWEEP_TOKEN to a long random string}
    deploy:
      replicas: 2
    restart: on-failure
