# localhost/python-bookworm: Debian's own Python 3.11 on the minbase image deploy/podman-base.sh imports. It stands in
# for python:3.11-slim-bookworm where no registry is reachable; the Dockerfile works on both (it makes its venv with
# `python3 -m venv`, which both have).
FROM localhost/bookworm
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends python3 python3-venv ca-certificates \
 && rm -rf /var/lib/apt/lists/*
CMD ["python3"]
