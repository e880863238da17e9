# IRMKG service image (CPU only).
FROM python:3.11-slim AS base

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    IRMKG_DATA_DIR=/data

# PyTorch first, from PyTorch's CPU wheel index: PyPI's default Linux wheel is a multi-GB CUDA build.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
RUN pip install --index-url "${TORCH_INDEX_URL}" torch==2.13.0

WORKDIR /srv/irmkg
COPY pyproject.toml README.md ./
COPY app ./app
COPY sim_worker ./sim_worker
COPY migrations ./migrations
RUN pip install .

RUN useradd --system --uid 10001 --home-dir /data irmkg && mkdir -p /data && chown irmkg /data
USER irmkg
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=3s --start-period=300s \
  CMD python -c "import urllib.request,sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz').status == 200 else 1)"

# The API (migrates, seeds and trains the first model on first start). The trainer runs as its own
# container in docker-compose.yml, so the API is started with --no-trainer there.
CMD ["irmkg", "serve", "--host", "0.0.0.0", "--port", "8000"]
