# IRMKG service image (CPU only): one image for the three services of docker-compose.yml — the API
# (`irmkg serve --no-trainer --no-worker`), the trainer (`irmkg trainer`) and the MuJoCo sim worker
# (`irmkg-sim work`, headless).
FROM python:3.11-slim AS base

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    IRMKG_DATA_DIR=/data

# PyTorch first, from PyTorch's CPU wheel index: PyPI's default Linux wheel is a multi-GB CUDA build.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
RUN pip install --index-url "${TORCH_INDEX_URL}" torch==2.13.0

WORKDIR /srv/irmkg
COPY pyproject.toml README.md constraints.txt ./
COPY app ./app
COPY sim_worker ./sim_worker
COPY migrations ./migrations
# Held to constraints.txt: the exact versions the test suite last passed with (torch above is its 2.13.0).
# psycopg: for the optional PostgreSQL profile (IRMKG_DATABASE_URL=postgresql+psycopg://…).
RUN pip install -c constraints.txt ".[postgres]"

RUN useradd --system --uid 10001 --home-dir /data irmkg && mkdir -p /data && chown irmkg /data
USER irmkg
VOLUME ["/data"]
EXPOSE 8000
# No HEALTHCHECK here: it would be inherited by every container of the image, and the trainer and the
# sim worker serve no HTTP. The API's health check is in docker-compose.yml.

# SIGTERM: uvicorn stops accepting, lets requests in flight finish (20 s), then the webhook dispatcher
# finishes its attempt in flight; docker-compose.yml gives each service a longer stop_grace_period.
STOPSIGNAL SIGTERM
CMD ["irmkg", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-trainer", "--no-worker"]
