# Quickstart: `make run` (set up and run the paper reproduction, `wmr reproduce`) and `make test`
# (set up and pass the tests).
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed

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
	$(VENV)/bin/ruff check wmr_sim controllers tests benchmarks examples

bench: $(STAMP)
	$(PY) benchmarks/bench_plant.py

train: $(STAMP)
	$(VENV)/bin/wmr train

run: $(STAMP)
	$(VENV)/bin/wmr reproduce

clean:
	rm -rf $(VENV) .pytest_cache
