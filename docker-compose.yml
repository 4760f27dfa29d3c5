# quadsim on many processes: PostgreSQL as the shared queue and result store, one API
# replica (no workers) and worker processes (no HTTP). Scale the workers with
#   docker compose up --scale worker=N
# Every replica and worker runs the same image; migrations run at start under an advisory
# lock, so any number may start at once.
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: quadsim
      POSTGRES_PASSWORD: quadsim
      POSTGRES_DB: quadsim
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U quadsim -d quadsim"]
      interval: 2s
      timeout: 3s
      retries: 30

  api:
    build: .
    image: quadsim
    command: ["--workers", "0"]
    environment:
      QUADSIM_DATABASE_URL: postgres://quadsim:quadsim@postgres:5432/quadsim
    ports:
      - "8080:8080"
    depends_on:
      postgres:
        condition: service_healthy

  worker:
    # Same build and tag as the API: compose builds it once (the second is all cache)
    # instead of trying to pull an image named `quadsim`.
    build: .
    image: quadsim
    entrypoint: ["quadsim", "worker"]
    environment:
      QUADSIM_DATABASE_URL: postgres://quadsim:quadsim@postgres:5432/quadsim
      # One simulation thread per worker container; scale containers, not threads.
      QUADSIM_WORKERS: "1"
    # A worker serves no HTTP: the image's /readyz check does not apply. A lost worker is
    # noticed by its lease instead (QUADSIM_LEASE_S, 30 s), and its job runs elsewhere.
    healthcheck:
      disable: true
    stop_grace_period: 30s
    depends_on:
      postgres:
        condition: service_healthy
      api:
        condition: service_started
    deploy:
      replicas: 2

volumes:
  pgdata:
