# coopt on a Ray cluster in containers: a Ray head, N Ray workers, the coordinator.
#   COOPT_TOKEN=$(openssl rand -hex 16) RAY_AUTH_TOKEN=$(openssl rand -hex 16) \
#     docker compose -f docker/compose.yaml up --build --scale ray-worker=4
# The API is published on 127.0.0.1:8000 only; every state-changing call needs
# COOPT_TOKEN (the coordinator binds 0.0.0.0 inside its container). The Ray
# cluster uses token authentication: all three roles share RAY_AUTH_TOKEN, so
# nothing else on the network can join it or submit code to it.
name: coopt

x-image: &image
  image: coopt:latest
  environment: &ray-auth
    RAY_AUTH_MODE: token
    RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:?set RAY_AUTH_TOKEN to a secret shared by the Ray cluster}
  shm_size: 2gb

services:
  ray-head:
    <<: *image
    build:
      context: ..
      dockerfile: docker/Dockerfile
    # The head schedules but does not train: trainer actors go to the workers.
    command: ["ray", "start", "--head", "--port=6379", "--num-cpus=0", "--include-dashboard=false", "--disable-usage-stats", "--block"]
    healthcheck:
      test: ["CMD", "ray", "status", "--address=127.0.0.1:6379"]
      interval: 10s
      timeout: 10s
      retries: 6

  ray-worker:
    <<: *image
    command: ["ray", "start", "--address=ray-head:6379", "--disable-usage-stats", "--block"]
    depends_on:
      ray-head:
        condition: service_healthy
    deploy:
      replicas: 2

  coordinator:
    <<: *image
    # A Ray driver needs a Ray node on its own host (a raylet and an object store beside it):
    # the coordinator's container joins the cluster with no CPUs, then serves.
    command:
      - sh
      - -c
      - >-
        ray start --address=ray-head:6379 --num-cpus=0 --disable-usage-stats
        && exec coopt serve --host 0.0.0.0 --port 8000 --data /data --ray-address ray-head:6379
    environment:
      <<: *ray-auth
      COOPT_TOKEN: ${COOPT_TOKEN:?set COOPT_TOKEN to a secret}
    ports:
      - "127.0.0.1:${COOPT_PORT:-8000}:8000"
    volumes:
      - coopt-data:/data
    depends_on:
      ray-head:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/healthz"]
      interval: 10s
      timeout: 5s
      retries: 6

volumes:
  coopt-data:
