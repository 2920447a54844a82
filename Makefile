# Two entry points for a newcomer: `make demo` (the main job) and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.jaxcilia-installed
BENCH_STAMP := $(VENV)/.jaxcilia-bench-installed
DEMO_DIR ?= demo_out
JOBS ?= 2

.PHONY: install demo test bench

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e ".[test,bench]"
	touch $(BENCH_STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/jaxcilia demo -o $(DEMO_DIR) --force

test: $(STAMP)
	$(PY) -m pytest -n $(JOBS) --dist loadfile -q --durations=15

bench: $(BENCH_STAMP)
	for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done
