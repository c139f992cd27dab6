# Duet — the only two commands a newcomer needs are `make run` and `make test`.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
FRONTEND := frontend

.PHONY: setup run test test-fast test-python test-frontend fuzz lint lint-imports bench openapi clean help

help:
	@echo "make run    set up, migrate var/duet.db, start backend + simulated rig gateway"
	@echo "make test   set up, then lint, Python tests (SQLite, PostgreSQL, Chromium), frontend tests, fuzz"
	@echo "make test-fast  the pure cores only (no processes, ptys, browsers, databases), under a minute"
	@echo "make fuzz   schemathesis against a real backend on loopback (every check, bounded)"
	@echo "make bench  run the benchmarks in bench/ (JSON on stdout)"

BIDS_VALIDATOR := tools/bids-validator

## setup: idempotent; each step reruns only when its inputs changed.
setup: $(VENV)/.stamp-deps $(FRONTEND)/node_modules/.stamp $(FRONTEND)/dist/index.html $(BIDS_VALIDATOR)/node_modules/.stamp

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.stamp-deps: $(VENV)/bin/python pyproject.toml constraints.txt
	$(PIP) install --quiet --upgrade "pip>=24"
	$(PIP) install --quiet -c constraints.txt -e ".[dev]"
	touch $@

$(FRONTEND)/node_modules/.stamp: $(FRONTEND)/package.json $(FRONTEND)/package-lock.json
	cd $(FRONTEND) && npm ci --no-audit --no-fund --loglevel=error
	touch $@

# The BIDS validator (npm), for the BIDS-Motion export's tests: its own package, not the app's.
$(BIDS_VALIDATOR)/node_modules/.stamp: $(BIDS_VALIDATOR)/package.json $(BIDS_VALIDATOR)/package-lock.json
	cd $(BIDS_VALIDATOR) && npm ci --no-audit --no-fund --loglevel=error
	touch $@

FRONTEND_SOURCES := $(shell find $(FRONTEND)/src $(FRONTEND)/index.html $(FRONTEND)/vite.config.ts $(FRONTEND)/tsconfig*.json -type f 2>/dev/null)
$(FRONTEND)/dist/index.html: $(FRONTEND)/node_modules/.stamp $(FRONTEND_SOURCES)
	cd $(FRONTEND) && npm run build --silent
	touch $@

run: setup
	@scripts/run.sh

## The import rules of docs/architecture.md ([tool.importlinter] in pyproject.toml).

lint: $(VENV)/.stamp-deps $(FRONTEND)/node_modules/.stamp
	$(VENV)/bin/ruff check backend contracts gateway training tests bench migrations
	$(VENV)/bin/ruff format --check backend contracts gateway training tests bench migrations
	$(VENV)/bin/mypy contracts training gateway backend
	$(MAKE) --no-print-directory lint-imports
	cd $(FRONTEND) && npm run lint --silent

lint-imports: $(VENV)/.stamp-deps
	$(VENV)/bin/lint-imports

## Test files spread over TEST_WORKERS processes (pytest-xdist; each file stays on one
## worker, so its module fixtures start once). Most tests wait on servers, browsers and
## ptys rather than compute, so three workers beat two cores' worth. TEST_WORKERS=0: serial.
## The pty tests (the 1 kHz firmware emulator, whose 100 ms watchdog is the protocol's and
## trips when the host starves it) run afterwards on their own, about 30 s, so the
## workers never starve them.
TEST_WORKERS ?= 3
test-python: setup
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile --durations=10 -m "not pty"
	$(PY) -m pytest -m pty --durations=5

## The pure cores: every test not marked processes, pty, browser, postgres, database or
## slow (the marks come from tests/support/markers.py). An unmarked test that starts a
## process or opens a pty fails here.
test-fast: $(VENV)/.stamp-deps
	@start=$$(date +%s); \
	DUET_TEST_FAST=1 $(PY) -m pytest -q -p no:cacheprovider \
	  -m "not processes and not pty and not browser and not postgres and not database and not slow"; \
	status=$$?; echo "test-fast: $$(( $$(date +%s) - start )) s"; exit $$status

test-frontend: $(FRONTEND)/node_modules/.stamp
	cd $(FRONTEND) && npm test --silent

## A real server on a free loopback port with a fresh SQLite database, schemathesis over its
## OpenAPI schema with every check; deterministic, DUET_FUZZ_EXAMPLES cases per operation.
fuzz: $(VENV)/.stamp-deps
	$(PY) -m tests.fuzz.run

test: setup lint test-python test-frontend fuzz

bench: setup
	@for script in bench/bench_*.py; do echo "# $$script" >&2; $(PY) $$script || exit 1; done

## Regenerate the committed OpenAPI schema and the frontend client from the backend, and the
## websocket schema, its TypeScript types and the example messages from contracts/.
openapi: $(VENV)/.stamp-deps $(FRONTEND)/node_modules/.stamp
	$(PY) -m backend openapi > $(FRONTEND)/openapi.json
	$(PY) -m backend metric-catalogue > $(FRONTEND)/src/metricCatalogue.gen.ts
	$(PY) -m backend assessment-catalogue > $(FRONTEND)/src/assessmentCatalogue.gen.ts
	$(PY) -m contracts schema > $(FRONTEND)/ws-schema.json
	$(PY) -m contracts fixtures > $(FRONTEND)/src/live/generated/fixtures.ts
	cd $(FRONTEND) && npm run generate

clean:
	rm -rf $(VENV) $(FRONTEND)/node_modules $(BIDS_VALIDATOR)/node_modules $(FRONTEND)/dist .pytest_cache .mypy_cache .ruff_cache
