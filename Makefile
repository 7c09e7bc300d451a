# Quickstart: `make test` (set up and pass the tests). `make run` (the paper reproduction) comes with the
# reproduction work; until then `make train` runs the supervised drive (eq. 27, 500 cycles).
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed

.PHONY: setup test lint clean bench train

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check wmr_sim controllers tests benchmarks

bench: $(STAMP)
	$(PY) benchmarks/bench_plant.py

train: $(STAMP)
	$(VENV)/bin/wmr train

clean:
	rm -rf $(VENV) .pytest_cache
