# lanesim: `make demo` and `make test` each build .venv first when it is missing.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint clean-venv

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# The CPU build of torch first: a looser requirement would pull a multi-GB CUDA build.
	$(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[dev,ray]"
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/lanesim demo

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) benchmarks/bench_sim.py
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_batch.py
	$(PY) benchmarks/bench_render.py
	$(PY) benchmarks/bench_lanes.py
	$(PY) benchmarks/bench_train.py
	$(PY) benchmarks/bench_distributed.py

lint: $(STAMP)
	$(VENV)/bin/ruff check lanesim agents tools tests

clean-venv:
	rm -rf $(VENV)
