# Two commands set everything up on a fresh machine:
#   make demo   creates .venv, installs bvhlab, runs the demo on a built-in scene
#   make test   creates .venv, installs bvhlab with its test extras, runs the tests
#   make tutorials / make docs   execute the notebooks / build the site (docs/_build/html)
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EXTRAS ?= test,bench,docs

.PHONY: demo test lint bench tutorials docs clean

lint: $(VENV)/.installed
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[$(EXTRAS)]'
	touch $@

demo: $(VENV)/.installed
	$(BIN)/bvhlab demo --out out/demo.png

test: $(VENV)/.installed
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q

# executes every tutorial (tutorials/NN_name.py, the jupytext source) into its .ipynb
tutorials: $(VENV)/.installed
	$(BIN)/ruff format -q tutorials
	$(BIN)/python tutorials/run.py

# the site (tutorials as executed + API reference) in docs/_build/html; warnings are errors
docs: $(VENV)/.installed
	$(BIN)/python -m sphinx -W -q -b html docs docs/_build/html

bench: $(VENV)/.installed
	$(BIN)/bvhlab bench build
	$(BIN)/bvhlab bench trace

clean:
	rm -rf $(VENV) out docs/_build docs/tutorials
