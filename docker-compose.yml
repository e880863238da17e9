# The API and the trainer share one SQLite file on a named volume (WAL mode; the trainer claims sessions
# with an atomic UPDATE … RETURNING). `docker compose up` then open http://localhost:8000/docs.
services:
  api:
    build: .
    image: irmkg:latest
    command: ["irmkg", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-trainer"]
    environment:
      IRMKG_DATA_DIR: /data
    ports:
      - "8000:8000"
    volumes:
      - irmkg-data:/data
    stop_grace_period: 30s

  trainer:
    image: irmkg:latest
    command: ["irmkg", "trainer"]
    environment:
      IRMKG_DATA_DIR: /data
    volumes:
      - irmkg-data:/data
    depends_on:
      api:
        condition: service_healthy
    stop_grace_period: 120s

volumes:
  irmkg-data:
