services:
  grasp:
    build: .
    ports:
      - "8000:8000"
    environment:
      GRASP_MODEL_STORE_DIR: /srv/model_store
      GRASP_MODEL_NAME: grasp-forest
      # With the dask profile up, /train jobs run their parallel work on the cluster:
      # GRASP_DASK_SCHEDULER: tcp://dask-scheduler:8786
    volumes:
      - ./model_store:/srv/model_store

  # `docker compose --profile dask up`: a Dask scheduler and a worker for training jobs (app/training/backend.py).
  # Workers get the frames with each task; they need the same code (this image), not the datasets.
  dask-scheduler:
    build: .
    profiles: ["dask"]
    command: ["dask", "scheduler", "--port", "8786"]
    ports:
      - "8786:8786"
  dask-worker:
    build: .
    profiles: ["dask"]
    command: ["dask", "worker", "tcp://dask-scheduler:8786", "--nthreads", "2"]
    depends_on:
      - dask-scheduler
