# The whole system in containers: the API, the trainer and MuJoCo sim workers, sharing one SQLite file on
# a named volume (WAL mode; sessions, jobs and webhook deliveries are claimed with atomic updates).
#
#   docker compose up -d api                                  # first start: migrates, seeds, trains the first
#   docker compose exec api cat /data/initial-admin.key       #   model; the first admin key is in this file (0600,
#   docker compose exec api rm /data/initial-admin.key        #   never in the log): store it, then delete the file
#   docker compose exec api irmkg keys create --role worker   # → IRMKG_SIM_API_KEY=… in ./.env
#   docker compose up -d --scale sim-worker=3                 # trainer + three workers
#   open http://localhost:8000/docs  ·  /dashboard  ·  /metrics
#   docker compose exec api irmkg models prune --keep 10 --yes  # free old model versions' artifacts
#
# PostgreSQL instead of SQLite (optional profile):
#   IRMKG_DATABASE_URL=postgresql+psycopg://irmkg:irmkg@postgres:5432/irmkg docker compose --profile postgres up -d
#
# Stopping: each service gets SIGTERM and a grace period longer than its own drain — the API finishes
# requests in flight (20 s) and the webhook attempt in flight; the trainer puts the session it was training
# back at the head of the queue (it runs first on the next start); a worker posts the outcome of its current
# episode (an unfinished lease would simply expire and the job run again).

x-irmkg: &irmkg
  image: irmkg:latest
  # A minimal init (tini) as PID 1 forwards SIGTERM and reaps zombies. Python as PID 1 ignores every signal
  # it has no handler for: `serve` has none while it migrates, seeds and trains the first model, so a
  # `docker compose stop` then waited out the grace period and ended in SIGKILL.
  init: true
  environment: &env
    IRMKG_DATA_DIR: /data
    IRMKG_DATABASE_URL: ${IRMKG_DATABASE_URL:-}            # empty: the SQLite file on the volume
    IRMKG_WEBHOOK_ALLOW_HTTP: ${IRMKG_WEBHOOK_ALLOW_HTTP:-false}
    # webhook receivers on private networks (the MES subnet, this compose network) must be listed: '["10.20.0.0/16"]'
    IRMKG_WEBHOOK_ALLOW_NETWORKS: ${IRMKG_WEBHOOK_ALLOW_NETWORKS:-[]}
    IRMKG_COOKIE_SECURE: ${IRMKG_COOKIE_SECURE:-false}                # true behind a TLS proxy
    # peers whose X-Forwarded-For/-Proto count (the sign-in limit's client address): a reverse proxy's address
    IRMKG_FORWARDED_ALLOW_IPS: ${IRMKG_FORWARDED_ALLOW_IPS:-127.0.0.1,::1}
    IRMKG_LOG_LEVEL: ${IRMKG_LOG_LEVEL:-info}                         # debug adds idle workers' empty polls
    IRMKG_WEBHOOK_RETENTION_DAYS: ${IRMKG_WEBHOOK_RETENTION_DAYS:-30} # the delivery log's; 0: for ever
    IRMKG_JOB_REVIEW_BELOW: ${IRMKG_JOB_REVIEW_BELOW:-0}             # hold irmkg jobs under this probability
    IRMKG_JOB_REVIEW_WITHIN_S: ${IRMKG_JOB_REVIEW_WITHIN_S:-28800}   # cancel a held job not released by then; 0: never
    IRMKG_JOB_REVIEW_REMIND_S: ${IRMKG_JOB_REVIEW_REMIND_S:-3600}    # a job.review_due webhook this long before; 0: none
  volumes:
    - irmkg-data:/data
  restart: unless-stopped

services:
  api:
    <<: *irmkg
    build: .
    command: ["irmkg", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-trainer", "--no-worker"]
    ports:
      # Loopback only by default: /docs and /metrics (see IRMKG_METRICS_ALLOW_FROM) would otherwise be open to
      # the plant network. To serve MES clients on other hosts: IRMKG_PUBLISH=0.0.0.0 (or the NIC's address).
      - "${IRMKG_PUBLISH:-127.0.0.1}:8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request,sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz').status == 200 else 1)"]
      interval: 15s
      timeout: 3s
      start_period: 300s   # the first start trains the initial model
    depends_on:
      postgres:
        condition: service_healthy
        required: false   # only with --profile postgres
    stop_grace_period: 40s

  trainer:
    <<: *irmkg
    command: ["irmkg", "trainer"]
    depends_on:
      api:
        condition: service_healthy   # the API migrates and seeds the database first
    stop_grace_period: 120s

  sim-worker:
    <<: *irmkg
    command: ["irmkg-sim", "work", "--server", "http://api:8000"]
    environment:
      <<: *env
      # A worker-role key (`irmkg keys create --role worker`), from ./.env or the environment / a secret store.
      # Unset, the worker stops at once saying so (and is retried a few times).
      IRMKG_SIM_API_KEY: ${IRMKG_SIM_API_KEY:-}
    volumes: []   # talks HTTP only; scale it: docker compose up --scale sim-worker=3
    restart: on-failure:5
    depends_on:
      api:
        condition: service_healthy
    stop_grace_period: 60s

  postgres:
    image: postgres:16
    profiles: ["postgres"]
    environment:
      POSTGRES_USER: irmkg
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-irmkg}
      POSTGRES_DB: irmkg
    volumes:
      - irmkg-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U irmkg -d irmkg"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

volumes:
  irmkg-data:
  irmkg-pg:
