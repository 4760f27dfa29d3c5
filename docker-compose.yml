# quadsim on many processes: PostgreSQL as the shared queue and result store, one API
# replica (no workers) and worker processes (no HTTP). Scale the workers with
#   docker compose up --scale worker=N
# Every replica and worker runs the same image; migrations run at start under an advisory
# lock, so any number may start at once.
#
# Secrets are not in this file: compose reads them from `.env` beside it (git-ignored),
#   cp deploy/compose.env.example .env   # then set the password and the API keys
# and refuses to start without them. The API is published on 127.0.0.1 only; set
# QUADSIM_BIND=0.0.0.0 in `.env` to publish it on every interface (keys are required).
# Checked in CI against the compose specification's schema (tests/python/compose_check.py).

# Shared by the three services: restart after a crash or a reboot, and descriptors for the
# connection cap (--max-connections 4096; Docker's default soft limit of 1024 held it to
# 958 in the review).
x-defaults: &defaults
  restart: unless-stopped
  ulimits:
    nofile:
      soft: 65536
      hard: 65536
  logging:
    driver: json-file
    options:
      max-size: "20m"
      max-file: "5"

services:
  postgres:
    <<: *defaults
    image: postgres:15
    environment:
      POSTGRES_USER: quadsim
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env (see deploy/compose.env.example)}
      POSTGRES_DB: quadsim
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U quadsim -d quadsim"]
      interval: 2s
      timeout: 3s
      retries: 30
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 2G

  api:
    <<: *defaults
    build: .
    image: quadsim
    command: ["--workers", "0"]
    environment:
      QUADSIM_DATABASE_URL: postgres://quadsim:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@postgres:5432/quadsim
      # OWNER:KEY pairs, comma separated: every /v1 request then needs a bearer key.
      QUADSIM_API_KEYS: ${QUADSIM_API_KEYS:?set QUADSIM_API_KEYS in .env (see deploy/compose.env.example)}
    ports:
      - "${QUADSIM_BIND:-127.0.0.1}:8080:8080"
    # The image's own probe, said here so every service states one.
    healthcheck:
      test: ["CMD", "quadsim", "healthcheck"]
      interval: 10s
      timeout: 5s
      start_period: 10s
      retries: 3
    stop_grace_period: 30s
    deploy:
      resources:
        limits:
          cpus: "1"
          memory: 512M
    depends_on:
      postgres:
        condition: service_healthy

  worker:
    <<: *defaults
    # Same build and tag as the API: compose builds it once (the second is all cache)
    # instead of trying to pull an image named `quadsim`.
    build: .
    image: quadsim
    entrypoint: ["quadsim", "worker"]
    environment:
      QUADSIM_DATABASE_URL: postgres://quadsim:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@postgres:5432/quadsim
      # One simulation thread per worker container; scale containers, not threads.
      QUADSIM_WORKERS: "1"
      # A worker serves no HTTP: it refreshes this file every 5 s while its thread lives
      # and the database takes a write, and the image's `quadsim healthcheck` reads it.
      QUADSIM_HEALTH_FILE: /tmp/quadsim-health
    healthcheck:
      test: ["CMD", "quadsim", "healthcheck"]
      interval: 10s
      timeout: 5s
      start_period: 10s
      retries: 3
    stop_grace_period: 30s
    deploy:
      replicas: 2
      resources:
        limits:
          cpus: "1"
          memory: 1G
    depends_on:
      postgres:
        condition: service_healthy
      api:
        condition: service_started

volumes:
  pgdata:
