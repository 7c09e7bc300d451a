# Quickstart: `make run` (set up and run the paper reproduction, `wmr reproduce`) and `make test`
# (set up and pass the tests); `make lint` (ruff's checks and formatting, mypy on the public surface) as CI runs it.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
LINTED  = wmr_sim controllers tests benchmarks examples

.PHONY: setup run test lint clean bench train

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,rl,ray,video]'
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check $(LINTED)
	$(VENV)/bin/ruff format --check $(LINTED)
	$(VENV)/bin/mypy

bench: $(STAMP)
	$(PY) benchmarks/bench_plant.py

train: $(STAMP)
	$(VENV)/bin/wmr train

run: $(STAMP)
	$(VENV)/bin/wmr reproduce

clean:
	rm -rf $(VENV) .pytest_cache
