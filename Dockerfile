# One image for the api and the worker: the frontend is built in a Node stage and served by
# the backend, so the runtime image needs no Node.
FROM node:20-bookworm-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
RUN npm run build

FROM python:3.11-slim-bookworm
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 OPENBLAS_NUM_THREADS=1 \
    NUMBA_CACHE_DIR=/app/numba-cache
WORKDIR /app
COPY pyproject.toml README.md ./
COPY fusion/ fusion/
COPY backend/ backend/
COPY migrations/ migrations/
COPY alembic.ini ./
RUN pip install --no-cache-dir .
COPY --from=frontend /src/frontend/dist frontend/dist
RUN useradd --create-home --uid 1000 app && mkdir -p /data /app/numba-cache \
    && chown app /data /app/numba-cache
USER app
# the numba kernels compiled into the image (a host with another CPU recompiles them once per
# worker at its start, never during a job)
RUN python -m fusion warmup
EXPOSE 8000
CMD ["python", "-m", "backend", "serve", "--host", "0.0.0.0", "--port", "8000"]
