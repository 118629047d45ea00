# Every target does its own set-up: a fresh machine needs only Python, pip and make.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
PYTEST_ARGS ?=

.PHONY: install lint typecheck test test-all db bench serve browser-deps clean clean-numba

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,bench]'
	touch $(STAMP)

lint: install
	$(VENV)/bin/ruff check planner server benchmarks cli tests
	$(VENV)/bin/ruff format --check planner server benchmarks cli tests

typecheck: install
	$(VENV)/bin/mypy

# Headless Chromium for the browser tests (Debian package; Playwright's own browser download
# does not work offline). Installs only when missing; needs root, as on CI.
browser-deps:
	@test -x /usr/bin/chromium || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium)

# Fast suite (coarse databases built by the tests themselves).
test: lint typecheck browser-deps
	$(VENV)/bin/pytest -m "not slow" $(PYTEST_ARGS)

# Everything, including the tests that build and query the default (eta = 4 deg) database.
test-all: lint typecheck browser-deps
	$(VENV)/bin/pytest $(PYTEST_ARGS)

db: install
	$(VENV)/bin/hybrid-planner db build

# The API on :8000 and the viewer on :8080 (HYBRID_PLANNER_* variables configure the rest).
# On a fresh machine the service builds the default database itself (once, cached, with a progress
# bar) while a second process compiles the planner's kernels (server.precompile); later starts load both.
serve: install
	$(VENV)/bin/hybrid-planner serve $(SERVE_ARGS)

bench: install
	$(VENV)/bin/hybrid-planner bench all --json benchmarks/latest.json --markdown benchmarks/RESULTS.md

# numba's on-disk cache (cache=True) is keyed by each kernel's own file, not by the modules it
# calls into: after moving a compiled function to another module, drop it with `make clean-numba`.
clean-numba:
	find planner -name '*.nbi' -delete -o -name '*.nbc' -delete

clean: clean-numba
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
