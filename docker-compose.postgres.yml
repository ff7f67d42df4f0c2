# The stack on PostgreSQL, the database for many workers (SQLite, the default, serialises every write):
#   docker-compose -f docker-compose.yml -f docker-compose.postgres.yml up -d --scale worker=4
# Set GRAINLAB_POSTGRES_PASSWORD (and GRAINLAB_API_TOKEN) in the environment or an .env file.
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: grainlab
      POSTGRES_DB: grainlab
      POSTGRES_PASSWORD: ${GRAINLAB_POSTGRES_PASSWORD:-grainlab}
    volumes:
      - grainlab-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "grainlab", "-d", "grainlab", "-h", "127.0.0.1"]
      interval: 5s
      retries: 20

  migrate:
    environment: &postgres-url
      GRAINLAB_DATABASE_URL: postgresql+psycopg://grainlab:${GRAINLAB_POSTGRES_PASSWORD:-grainlab}@postgres:5432/grainlab
    depends_on:
      postgres:
        condition: service_healthy

  api:
    environment: *postgres-url
    depends_on:
      postgres:
        condition: service_healthy

  worker:
    environment: *postgres-url
    depends_on:
      postgres:
        condition: service_healthy

volumes:
  grainlab-postgres:
