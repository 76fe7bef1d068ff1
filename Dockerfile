# The grasp-rectangle service's image; `make image` builds it with docker or podman (README, "Container and
# compose"). The same image runs the API (the default command) and the compose stack's trainer (Dask).
#
# BASE_IMAGE: any Debian bookworm image with Python 3.11 and its venv module. The default is the official one;
# where no registry is reachable, deploy/podman-base.sh makes localhost/python-bookworm from Debian's packages.
ARG BASE_IMAGE=python:3.11-slim-bookworm
FROM ${BASE_IMAGE}

# tini: PID 1 that forwards signals and reaps the training job's orphaned helper processes. libgomp1: OpenMP for
# the numeric wheels. (open3d and the GL libraries it imports with are the fpfh extra's, not in this image.)
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        tini libgomp1 \
 && rm -rf /var/lib/apt/lists/*

RUN groupadd --gid 10001 grasp \
 && useradd --uid 10001 --gid grasp --create-home --home-dir /home/grasp --shell /usr/sbin/nologin grasp

# One venv on either base (python:3.11-slim's Python lives in /usr/local, Debian's in /usr).
ENV VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONUNBUFFERED=1
RUN python3 -m venv /opt/venv

# The dependencies first, read from pyproject.toml alone (with the dask extra: the trainer runs Dask), so that an
# edit to the code reuses this layer; only a change to pyproject.toml reinstalls them.
WORKDIR /srv
COPY pyproject.toml ./
# Where pip must trust another CA (a TLS-inspecting proxy): mount the bundle into the build and name it here, e.g.
# podman build -v /etc/ssl/certs/ca-certificates.crt:/run/host-ca.crt:ro --build-arg PIP_CERT=/run/host-ca.crt
# (what `make image` does with podman). Empty, the default: pip's own bundle.
ARG PIP_CERT=
RUN python -c 'import tomllib; p = tomllib.load(open("pyproject.toml", "rb"))["project"]; \
print("\n".join(p["dependencies"] + p["optional-dependencies"]["dask"]))' > /tmp/requirements.txt \
 && if [ -z "$PIP_CERT" ]; then unset PIP_CERT; fi \
 && pip install -r /tmp/requirements.txt \
 && rm /tmp/requirements.txt

# The code, importable from /srv by every process (uvicorn, the training worker it starts, dask workers), read-only
# for the service's user; compiled to bytecode here, since that user cannot write __pycache__ beside it.
COPY clients ./clients
COPY app ./app
RUN python -m compileall -q app clients
ENV PYTHONPATH=/srv

# The shipped models twice: /srv/model_store is the store the service uses (a volume goes there in the compose
# stack), /opt/grasp/model_store the pristine copy the entrypoint seeds an empty store from.
COPY model_store /opt/grasp/model_store
COPY --chown=grasp:grasp model_store /srv/model_store
COPY deploy/entrypoint.sh deploy/healthcheck.py deploy/warm.py /opt/grasp/

# The numba cache, compiled at build time by the service's user. numba reads a cache only from a folder it can
# write to (its locator checks by creating a file), hence the folder is that user's; with the cache complete it
# only reads it at run time. The cache is for the build machine's CPU: on another CPU model numba compiles the
# kernels at a container's first start instead (README: the first start of a fresh install) and caches them.
ENV NUMBA_CACHE_DIR=/var/cache/grasp/numba \
    GRASP_MODEL_STORE_DIR=/srv/model_store \
    HOME=/home/grasp
RUN install -d -o grasp -g grasp /var/cache/grasp/numba
USER grasp
RUN python /opt/grasp/warm.py

# uvicorn reads every option from UVICORN_* (workers, UVICORN_LIMIT_CONCURRENCY, UVICORN_TIMEOUT_KEEP_ALIVE, …);
# the service its GRASP_* settings (README, "Asking for a grasp"). Requests under way get 8 s to finish on a stop,
# within the 10 s docker and podman wait before they kill.
ENV UVICORN_HOST=0.0.0.0 \
    UVICORN_PORT=8000 \
    UVICORN_WORKERS=1 \
    UVICORN_TIMEOUT_KEEP_ALIVE=5 \
    UVICORN_TIMEOUT_GRACEFUL_SHUTDOWN=8
EXPOSE 8000
# /ready, not /health: a replica is healthy once it has a model to answer with.
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 CMD ["python", "/opt/grasp/healthcheck.py"]
ENTRYPOINT ["tini", "--", "/opt/grasp/entrypoint.sh"]
CMD ["uvicorn", "--factory", "app.main:create_app"]
