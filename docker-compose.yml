# One host: `docker compose up`. Many workers: `docker compose up --scale worker=N`.
# Set GRAINLAB_API_TOKEN (and GRAINLAB_DATABASE_URL for PostgreSQL) in the environment or an .env file.
services:
  redis:
    image: redis:7
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 10

  # the database to the code's schema revision before the API and the worker start (they refuse
  # a database behind it); a database already there is left as it is
  migrate:
    build: .
    image: grainlab:latest
    # as root only to hand a data volume of an older, root-run image to the service's user; then as it
    user: "0"
    command: ["sh", "-c", "find /data ! -user grainlab -exec chown grainlab:grainlab {} + &&
              exec setpriv --reuid=grainlab --regid=grainlab --init-groups python -m storage.migrate upgrade head"]
    environment: &grainlab-env
      GRAINLAB_REDIS_URL: redis://redis:6379/0
      GRAINLAB_DATA_DIR: /data
      GRAINLAB_DATABASE_URL: ${GRAINLAB_DATABASE_URL:-}
      GRAINLAB_API_TOKEN: ${GRAINLAB_API_TOKEN:-dev-token}
      # production: every service refuses to start with the default token above
      GRAINLAB_ENVIRONMENT: ${GRAINLAB_ENVIRONMENT:-development}
      # the service name answers too (containers of this network call http://api:8000)
      GRAINLAB_ALLOWED_HOSTS: api,${GRAINLAB_ALLOWED_HOSTS:-}
      GRAINLAB_TRUSTED_PROXIES: ${GRAINLAB_TRUSTED_PROXIES:-}
      GRAINLAB_YADE_THREADS: ${GRAINLAB_YADE_THREADS:-1}
      GRAINLAB_PREPARE_THREADS: ${GRAINLAB_PREPARE_THREADS:-}
      GRAINLAB_YADE_ALLOCATOR: ${GRAINLAB_YADE_ALLOCATOR:-jemalloc}
    volumes:
      - grainlab-data:/data
    restart: "no"

  api:
    build: .
    image: grainlab:latest
    # X-Forwarded-* are believed from GRAINLAB_TRUSTED_PROXIES only, not by uvicorn
    command: ["uvicorn", "api.main:app", "--host", "0.0.0.0", "--port", "8000", "--no-proxy-headers"]
    environment: *grainlab-env
    volumes:
      - grainlab-data:/data
    # on this machine's loopback only, unless GRAINLAB_BIND says otherwise (0.0.0.0: every interface)
    ports:
      - "${GRAINLAB_BIND:-127.0.0.1}:${GRAINLAB_PORT:-8000}:8000"
    depends_on:
      redis:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/api/health"]
      interval: 10s
      retries: 12

  worker:
    build: .
    image: grainlab:latest
    command: ["celery", "-A", "workers.app", "worker", "--loglevel=INFO", "--concurrency=1",
              "--prefetch-multiplier=1", "-Q", "grainlab"]
    environment: *grainlab-env
    # `docker compose stop` sends SIGTERM to celery (PID 1): a warm shutdown in which running cases
    # are interrupted and requeued within seconds (docs/reliability.md); SIGKILL only after the grace
    stop_signal: SIGTERM
    stop_grace_period: 25s
    # the worker answers its broker's ping (Celery's remote control, over Redis)
    healthcheck:
      test: ["CMD-SHELL", "celery -A workers.app inspect ping -d celery@$$HOSTNAME --timeout 10 >/dev/null"]
      interval: 30s
      timeout: 20s
      retries: 3
      start_period: 20s
    volumes:
      - grainlab-data:/data
    depends_on:
      redis:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully
      api:
        condition: service_started

volumes:
  grainlab-data:
