# Two commands set everything up on a fresh machine:
#   make demo   creates .venv, installs bvhlab, runs the demo on a built-in scene
#   make test   creates .venv, installs bvhlab with its test extras, runs the tests
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EXTRAS ?= test,bench

.PHONY: demo test lint bench clean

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

bench: $(VENV)/.installed
	$(BIN)/bvhlab bench build
	$(BIN)/bvhlab bench trace

clean:
	rm -rf $(VENV) out
