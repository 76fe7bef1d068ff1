FROM python:3.11-slim-bookworm

# open3d needs these to import headless.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libusb-1.0-0 libgl1 libegl1 libgomp1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /srv
COPY pyproject.toml README.md ./
COPY app ./app
COPY clients ./clients
# The dask extra: the same image serves, and runs the optional Dask scheduler and workers (docker-compose.yml).
RUN pip install --no-cache-dir ".[dask]"
COPY model_store ./model_store

ENV GRASP_MODEL_STORE_DIR=/srv/model_store
EXPOSE 8000
HEALTHCHECK CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health')"
CMD ["uvicorn", "--factory", "app.main:create_app", "--host", "0.0.0.0", "--port", "8000"]
