# Single entry point for users and CI.  `make run` and `make test` do all the set-up.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin
HOST ?= 127.0.0.1
PORT ?= 8000
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: run test test-s3 install install-dev frontend migrate lint typecheck unit e2e bench bench-service bench-dashboard demo matrix sync-sweep clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e .
	$(PY) -m fusion warmup
	touch $@

$(VENV)/.installed-dev: $(VENV)/.installed
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

install: $(VENV)/.installed
install-dev: $(VENV)/.installed-dev

FRONTEND_SRC := $(shell find frontend/src frontend/index.html frontend/package.json frontend/vite.config.ts -type f 2>/dev/null)
frontend/dist/index.html: $(FRONTEND_SRC)
	cd frontend && npm ci --no-audit --no-fund && npm run build

frontend: frontend/dist/index.html

migrate: install
	$(PY) -m backend migrate

## Start the service with the embedded default: SQLite + stored files under ./data, jobs in
## local worker processes, a simulated demo recording processed on first start.
run: install frontend
	$(PY) -m backend migrate
	DEMO=$${DEMO:-1} $(PY) -m backend serve --host $(HOST) --port $(PORT)

lint: install-dev
	$(BIN)/ruff check .

typecheck: install-dev
	$(BIN)/mypy fusion backend

## Everything: lint, types, frontend unit tests, then every pytest layer (numerics, API on
## SQLite and PostgreSQL when TEST_POSTGRES_URL is set, Celery when REDIS_URL is set, browser
## tests in Chromium when /usr/bin/chromium exists). Skipped tests are listed with the reason.
test: install-dev frontend
	$(BIN)/ruff check .
	$(BIN)/mypy fusion backend
	cd frontend && npm test
	$(BIN)/pytest -ra --durations=30

unit: install-dev
	$(BIN)/pytest -ra tests/fusion tests/backend

## The whole API test suite with every stored file in an S3 bucket (a moto server on loopback,
## started and stopped by the tests) instead of the data folder.
test-s3: install-dev
	TEST_STORAGE=s3 $(BIN)/pytest -ra tests/backend

bench: install-dev
	$(PY) scripts/bench_kalman.py
	$(PY) scripts/bench_chain.py
	$(PY) scripts/bench_cli.py
	$(PY) scripts/bench_readers.py
	$(PY) scripts/bench_sweep.py
	$(PY) scripts/bench_augmented.py --memory-only

## the service: upload-to-results, decimated series, memory during a 100 MB upload, the service
## rows of the performance table (upload -> first solution vs the chain, job wait, 30 uploads at
## once); the dashboard in Chromium on a 60-minute recording; load; a sweep of 64
## configurations over the 60-minute recording on 1 and on 2 workers
bench-service: install-dev frontend
	$(PY) scripts/bench_service.py
	$(PY) scripts/bench_dashboard.py
	$(PY) scripts/load_test.py
	$(PY) scripts/bench_sweep_workers.py

## the solution page in Chromium on a 60-minute recording: interactive, zoom coarse/detail,
## long tasks, bytes per series response, against the dashboard targets
bench-dashboard: install-dev frontend
	$(PY) scripts/bench_dashboard.py

## The configuration matrix (tests/fusion/test_config_matrix.py, tests/backend/
## test_config_matrix_api.py) with many more drawn combinations than CI runs; hypothesis prints
## the examples run per test. MATRIX_EXAMPLES / MATRIX_CLI_EXAMPLES / MATRIX_API_EXAMPLES.
matrix: install-dev
	MATRIX_EXAMPLES=$${MATRIX_EXAMPLES:-2000} MATRIX_CLI_EXAMPLES=$${MATRIX_CLI_EXAMPLES:-40} \
	MATRIX_API_EXAMPLES=$${MATRIX_API_EXAMPLES:-40} $(BIN)/pytest -q -ra \
	  --hypothesis-show-statistics tests/fusion/test_config_matrix.py \
	  tests/backend/test_config_matrix_api.py

## The DAQ-to-GPS time sync over DAQ rates, clock errors, rise times, run lengths, marker
## placements and missing pulses (scripts/sync_sweep.py; the table in docs/sync.md). Exit 1 when
## a target is missed. SYNC_PHASES start phases per case (default 6).
sync-sweep: install
	$(PY) scripts/sync_sweep.py --phases $${SYNC_PHASES:-6} --jobs $${SYNC_JOBS:-2}

demo: install
	$(PY) -m fusion.simulate data/demo-run --seed 7

clean:
	rm -rf $(VENV) frontend/node_modules frontend/dist .pytest_cache .mypy_cache .ruff_cache
