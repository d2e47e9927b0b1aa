# Set-up is part of every target: a fresh clone needs only `make run` or `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: run test test-slow test-all bench docs clean postgres chromium results-budget

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

## The main job: the default experiment (narrow space, max-height reward, 100 seeds).
run: $(STAMP)
	$(VENV)/bin/pogo run

## Debian's PostgreSQL server, which the store tests run against (installed if missing).
postgres:
	sh scripts/ensure-postgres

## Debian's Chromium, which the browser tests of `pogo report --html` drive (installed if missing).
chromium:
	sh scripts/ensure-chromium

## The checks of the code itself: ruff, and the layers as an import-linter contract (.importlinter).
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports

## The lint, then all fast tests (a few minutes on 2 cores), SQLite, a real PostgreSQL server and Chromium.
test: $(STAMP) postgres chromium lint
	$(PY) -m pytest -q

## Slow tests (training end to end); CI runs these too.
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

test-all: test test-slow

## Benchmarks: one command, ratios against baselines measured in the same run.
bench: $(STAMP)
	$(PY) -m benchmarks

## The runs of docs/results/budget.md into results/budget.db (about 3 hours; rerun to resume).
results-budget: $(STAMP)
	sh scripts/results-budget

## The documentation site (mkdocs-material) into site/; --strict fails on any broken link or API page.
docs: $(STAMP)
	$(PY) -m mkdocs build --strict -d site

clean:
	rm -rf $(VENV) build dist site *.egg-info
