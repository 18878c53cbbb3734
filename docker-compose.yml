# Production-like deployment: PostgreSQL, Redis, MinIO (the S3-compatible store of every stored
# file), the API and N Celery workers. No volume is shared between the API and the workers:
# they share the database, the broker and the bucket, so each service may run on another host
# (README "Several hosts").  `docker compose up --scale worker=4`.
name: imu-dgps-fieldrun

x-app-env: &app-env
  DATABASE_URL: postgresql+psycopg://fieldrun:${POSTGRES_PASSWORD:-fieldrun}@postgres:5432/fieldrun
  REDIS_URL: redis://redis:6379/0
  JOB_BACKEND: celery
  # stored files in the bucket; DATA_DIR is only this container's staging area and read cache
  STORAGE_URL: s3://${S3_BUCKET:-fieldrun}/files
  S3_ENDPOINT_URL: http://minio:9000
  S3_REGION: us-east-1
  S3_ACCESS_KEY_ID: ${MINIO_ROOT_USER:-fieldrun}
  S3_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD in the environment or an .env file}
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

  # the object store: every uploaded file, preprocessed recording and result table
  minio:
    image: minio/minio
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-fieldrun}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD in the environment or an .env file}
    volumes:
      - objects:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 3s
      retries: 20

  # one-shot: the database at the latest Alembic revision and the bucket made (when missing)
  # before the api and the workers start
  migrate:
    build: .
    environment: *app-env
    command: ["sh", "-c", "python -m backend migrate && python -m backend init-storage"]
    depends_on:
      postgres:
        condition: service_healthy
      minio:
        condition: service_healthy
    restart: "no"

  api:
    build: .
    environment: *app-env
    ports:
      - "8000:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
      minio:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request,sys; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/api/v1/ready').status == 200 else 1)"]
      interval: 10s
      timeout: 5s
      retries: 10

  # scale with `docker compose up --scale worker=4`: a sweep's chunks spread over all of them
  worker:
    build: .
    environment: *app-env
    command: ["celery", "-A", "backend.jobs.celery_app", "worker", "--loglevel=INFO", "--concurrency=1"]
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
      minio:
        condition: service_healthy

volumes:
  pgdata:
  redisdata:
  objects:
