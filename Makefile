# lanesim: `make demo` and `make test` each build .venv first when it is missing.
#
# PYTHON is the interpreter .venv is made from (Python 3.11 or newer), e.g.
#   make test PYTHON=/usr/local/bin/python3.12
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.installed-docs

.PHONY: demo test test-fast lint docs docs-serve bench clean-venv

# torch comes first, pinned: on this project's machines `torch==2.13.0` is a local CPU
# wheel. On a machine with the public index, pip's default torch for Linux is a CUDA
# build (several GB with its nvidia-* wheels); for the CPU build there, run first
#   .venv/bin/pip install torch --index-url https://download.pytorch.org/whl/cpu
# and the pinned line below then installs nothing more.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "lanesim: installing into $(VENV): pip, torch 2.13 (CPU), then lanesim with SUMO 1.28,"
	@echo "         Gymnasium, OpenCV, Ray and the test tools (first time ~3 min, ~2 GB)"
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[dev,ray]"
	@touch $(STAMP)

$(DOCS_STAMP): $(STAMP)
	@echo "lanesim: installing the docs tools (mkdocs-material, mkdocstrings) into $(VENV)"
	$(PY) -m pip install --quiet -e ".[docs]"
	@touch $(DOCS_STAMP)

demo: $(STAMP)
	$(VENV)/bin/lanesim demo

# The suite tests the docs site's hooks too, so it needs the docs tools.
test: $(DOCS_STAMP)
	$(PY) -m pytest

# The unit tests: everything not marked `sumo` or `slow` (no simulation, no worker
# processes; under a minute here).
test-fast: $(STAMP)
	$(PY) -m pytest -m "not sumo and not slow" -q

lint: $(STAMP)
	$(VENV)/bin/ruff check lanesim tests benchmarks studies scripts examples docs
	$(VENV)/bin/lint-imports

docs: $(DOCS_STAMP)
	$(VENV)/bin/mkdocs build --strict --site-dir site

docs-serve: $(DOCS_STAMP)
	$(VENV)/bin/mkdocs serve

bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) benchmarks/bench_sim.py
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_batch.py
	$(PY) benchmarks/bench_render.py
	$(PY) benchmarks/bench_lanes.py
	$(PY) benchmarks/bench_train.py
	$(PY) benchmarks/bench_distributed.py

clean-venv:
	rm -rf $(VENV)
