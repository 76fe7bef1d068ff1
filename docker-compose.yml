# The service's stack: `make compose-up` / `make compose-down` with docker or podman (README, "Container and
# compose"); `docker compose up -d --build` works as well.
#
#   lb                 nginx on 127.0.0.1:${LB_PORT:-8000}, taking the api replicas in turn (X-Upstream: which)
#   api (2 replicas)   the service; each follows the store's `latest` pointer, so a version a job publishes
#                      reaches both. A /train job's worker runs in the replica that took the request and sends its
#                      parallel work (features, search rounds, trees) to the trainer.
#   trainer-scheduler  the Dask scheduler the jobs submit to (GRASP_DASK_SCHEDULER)
#   trainer            the Dask worker(s) that compute; `--scale trainer=N` for more
#
# Volumes: model_store, shared by the replicas (models, `latest`, the jobs' records and locks); a new one starts with
# the image's models (the engine copies them in, and the entrypoint seeds a store that lacks them). The datasets
# folder ${GRASP_DATA_DIR}, read-only at /data: the only place /train may read.
name: grasp

x-service-image: &service-image
  image: ${GRASP_IMAGE:-grasp-rectangle-service:latest}
  build:
    context: .
    args:
      BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim-bookworm}

services:
  lb:
    image: ${GRASP_LB_IMAGE:-grasp-rectangle-lb:latest}
    build:
      context: deploy
      dockerfile: lb.Dockerfile
      args:
        BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim-bookworm}
    ports:
      - "127.0.0.1:${LB_PORT:-8000}:8080"
    environment:
      GRASP_LB_UPSTREAM: api:8000
      GRASP_LB_MAX_BODY: 33m  # the service's GRASP_MAX_UPLOAD_BYTES (32 MiB) and the form's framing
      GRASP_LB_TIMEOUT: 60
    depends_on:
      - api

  api:
    <<: *service-image
    deploy:
      mode: replicated  # the spec's default, spelt out: podman-compose counts replicas only with it
      replicas: 2
    environment:
      GRASP_MODEL_STORE_DIR: /srv/model_store
      GRASP_MODEL_NAME: ${GRASP_MODEL_NAME:-grasp-forest}
      GRASP_RELOAD_INTERVAL_S: ${GRASP_RELOAD_INTERVAL_S:-2}
      GRASP_DATA_ROOTS: /data
      GRASP_DASK_SCHEDULER: tcp://trainer-scheduler:8786
      GRASP_API_KEY: ${GRASP_API_KEY:-}  # empty: /train and activation need no key
      GRASP_LOG_LEVEL: ${GRASP_LOG_LEVEL:-INFO}
      # Detections at once per replica (the service's default: one per core it may use) and a detection's budget
      # in seconds (default 10).
      GRASP_MAX_CONCURRENCY: ${GRASP_MAX_CONCURRENCY:-2}
      GRASP_REQUEST_TIMEOUT_S: ${GRASP_REQUEST_TIMEOUT_S:-10}
      # uvicorn reads its options from UVICORN_*: processes per replica (each loads the model), connections
      # beyond which it answers 503 (empty: no limit), idle keep-alive seconds.
      UVICORN_WORKERS: ${UVICORN_WORKERS:-1}
      UVICORN_LIMIT_CONCURRENCY: ${UVICORN_LIMIT_CONCURRENCY:-}
      UVICORN_TIMEOUT_KEEP_ALIVE: ${UVICORN_TIMEOUT_KEEP_ALIVE:-5}
      # Behind lb: trust its X-Forwarded-* headers (the links /train answers name the lb's address).
      UVICORN_FORWARDED_ALLOW_IPS: "*"
    volumes:
      - model_store:/srv/model_store
      - ${GRASP_DATA_DIR:-./deploy/no-data}:/data:ro

  trainer-scheduler:
    <<: *service-image
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    healthcheck:
      disable: true  # the image's check is the API's /ready

  trainer:
    <<: *service-image
    # The job's frames come with each task: the workers need the code (this image), not the datasets or the store.
    command:
      - dask
      - worker
      - tcp://trainer-scheduler:8786
      - --nworkers
      - "${TRAINER_PROCESSES:-1}"
      - --nthreads
      - "${TRAINER_THREADS:-2}"
      - --no-dashboard
    depends_on:
      - trainer-scheduler
    healthcheck:
      disable: true

volumes:
  model_store:
