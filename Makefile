# Set-up on a fresh machine, each target installing only what it needs:
#   make demo    creates .venv, installs bvhlab alone (numpy, trimesh, OpenImageIO, tqdm, pooch), runs the demo
#   make test    installs the `test` extra (pytest, warp, pyvista, matplotlib, ...), runs ruff and the tests
#   make bench   installs the `bench` extra (Embree, Open3D, rtree), runs the benchmarks
#   make tutorials  executes every tutorial notebook; make docs  builds the site (docs/_build/html)
# The real meshes come from BVHLAB_DATA (default ../shared/data beside the checkout, when present)
# or from `bvhlab data fetch NAME` (a per-user cache).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
SHARED_DATA := $(abspath ../shared/data)
BVHLAB_DATA ?= $(if $(wildcard $(SHARED_DATA)),$(SHARED_DATA),)
export BVHLAB_DATA
# test workers: one per core this process may use, at most 4 (each holds a warp runtime)
TEST_WORKERS ?= $(shell $(PYTHON) -c "import os; print(min(4, len(os.sched_getaffinity(0))))" 2>/dev/null || echo 1)

.PHONY: demo test lint bench tutorials docs data-verify clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# one stamp per extra: installing the test extra never pulls in the bench peers
$(VENV)/.installed-base: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e .
	touch $@

$(VENV)/.installed-%: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[$*]'
	touch $@

demo: $(VENV)/.installed-base
	$(BIN)/bvhlab demo --out out/demo.png

lint: $(VENV)/.installed-test
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

test: $(VENV)/.installed-test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS)

# executes every tutorial (tutorials/NN_name.py, the jupytext source) into its .ipynb
tutorials: $(VENV)/.installed-test
	$(BIN)/ruff format -q tutorials
	$(BIN)/python tutorials/run.py

# the site (tutorials as executed + API reference) in docs/_build/html; warnings are errors
docs: $(VENV)/.installed-docs
	$(BIN)/python -m sphinx -W -q -b html docs docs/_build/html

bench: $(VENV)/.installed-bench
	$(BIN)/bvhlab bench build
	$(BIN)/bvhlab bench trace
	$(BIN)/python benchmarks/cpu_table.py

data-verify: $(VENV)/.installed-base
	$(BIN)/bvhlab data verify $(BVHLAB_DATA)

clean:
	rm -rf $(VENV) out
