# depth_design — set-up contract: `make demo` and `make test` on a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
EXTRAS := test,dev,docs,dask
DEMO_OUT ?= results/paper

.PHONY: setup demo test lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]'
	touch $(STAMP)

demo: setup
	$(BIN)/depth-design simulate --out $(DEMO_OUT) --force

test: setup
	$(BIN)/python -m pytest

lint: setup
	$(BIN)/ruff check depth_design tests
	$(BIN)/ruff format --check depth_design tests
	$(BIN)/mypy

clean:
	rm -rf $(VENV) results site .pytest_cache .mypy_cache .ruff_cache
