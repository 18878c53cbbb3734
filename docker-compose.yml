# Production-like deployment: PostgreSQL, Redis, the API and N Celery workers sharing one
# volume of stored files.  `docker compose up --scale worker=4`.
name: imu-dgps-fieldrun

x-app-env: &app-env
  DATABASE_URL: postgresql+psycopg://fieldrun:${POSTGRES_PASSWORD:-fieldrun}@postgres:5432/fieldrun
  REDIS_URL: redis://redis:6379/0
  JOB_BACKEND: celery
  DATA_DIR: /data
  DEMO: "0"
  OPENBLAS_NUM_THREADS: "1"
  AUTH_MODE: accounts
  SECRET_KEY: ${SECRET_KEY:?set SECRET_KEY in the environment or an .env file}
  ADMIN_EMAIL: ${ADMIN_EMAIL:-}
  ADMIN_PASSWORD: ${ADMIN_PASSWORD:-}
  COOKIE_SECURE: ${COOKIE_SECURE:-0}

services:
  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: fieldrun
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-fieldrun}
      POSTGRES_DB: fieldrun
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U fieldrun -d fieldrun"]
      interval: 5s
      timeout: 3s
      retries: 20

  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20

  # one-shot: bring the database to the latest Alembic revision before the api starts
  migrate:
    build: .
    environment: *app-env
    command: ["python", "-m", "backend", "migrate"]
    depends_on:
      postgres:
        condition: service_healthy
    restart: "no"

  api:
    build: .
    environment: *app-env
    ports:
      - "8000:8000"
    volumes:
      - files:/data
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request,sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health').status == 200 else 1)"]
      interval: 10s
      timeout: 5s
      retries: 10

  worker:
    build: .
    environment: *app-env
    command: ["celery", "-A", "backend.jobs.celery_app", "worker", "--loglevel=INFO", "--concurrency=1"]
    volumes:
      - files:/data
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy

volumes:
  pgdata:
  redisdata:
  files:
