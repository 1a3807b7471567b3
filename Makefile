# Everything runs in the project-local virtual environment .venv, which these
# targets create on first use and refresh whenever pyproject.toml changes.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: demo test verify bench docs sysdeps clean

demo: $(VENV)/.core           ## run the main job on its embedded default
	$(BIN)/ioi demo

test: $(VENV)/.test sysdeps   ## install what the tests need, then lint, type-check and run them all
	$(BIN)/ruff check ioi_fsm perception adapters tests bench docs
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

verify: $(VENV)/.core         ## model-check both shipped specs
	$(BIN)/ioi verify spec/ioi.yaml spec/av_ioi.yaml

bench: $(VENV)/.test          ## engine vs transitions adapter, and verify time
	$(BIN)/python bench/bench_engine.py

docs: $(VENV)/.core sysdeps   ## regenerate the diagrams and generated tables under docs/
	$(BIN)/python docs/generate.py

# Graphviz draws the SVG/PNG diagrams; installed with apt-get when running as root
# (as CI does), otherwise the tests that need it are skipped and say so.
sysdeps:
	@command -v dot >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { apt-get update -q >/dev/null && apt-get install -y -q graphviz >/dev/null; } ; } || \
	  echo "note: Graphviz (dot) is not installed: SVG/PNG tests will be skipped"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || { [ "$$(id -u)" = 0 ] && apt-get update -q && \
	  apt-get install -y -q python3-venv && $(PYTHON) -m venv $(VENV); }
	$(BIN)/python -m pip install -q --upgrade pip

$(VENV)/.core: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e .
	touch $@

$(VENV)/.test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $@ $(VENV)/.core

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache .hypothesis
