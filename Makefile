# depth_design — set-up contract: `make demo` and `make test` on a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
EXTRAS := test,dev,docs,dask,notebook
DEMO_OUT ?= results/paper

.PHONY: setup browser compiler demo test docs lint clean

setup: $(STAMP) browser compiler

# Debian's chromium, for the report's browser test (Playwright drives it; it downloads nothing)
browser:
	@test -x /usr/bin/chromium || { \
	  echo "installing Debian's chromium for the browser test"; \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
	    >/dev/null 2>&1 || echo "warning: could not install chromium (not root?)"; }

# a C compiler, for the exported controller's test (it is skipped, and says so, without one)
compiler:
	@command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || { \
	  echo "installing gcc for the exported C controller's test"; \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc libc6-dev; } \
	    >/dev/null 2>&1 || echo "warning: could not install gcc (not root?)"; }

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]'
	touch $(STAMP)

demo: setup
	$(BIN)/depth-design simulate --out $(DEMO_OUT)/simulation --force
	$(BIN)/depth-design report --out $(DEMO_OUT)/report --force
	@echo $(DEMO_OUT)/report/report.html

# the suite on every core (pytest-xdist); the notebooks and the docs site, which executes
# them, on one worker, so each notebook runs once. The batch loop of each structure is
# compiled first, once, a process per core (tests/compile_kernels.py), not by every worker;
# should that fail, the suite still runs and reports each failing test itself.
TEST_WORKERS ?= auto
test: setup
	-$(BIN)/python tests/compile_kernels.py
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup

docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site
	@echo site/index.html

lint: setup
	$(BIN)/ruff check depth_design tests docs notebooks benchmarks
	$(BIN)/ruff format --check depth_design tests docs notebooks benchmarks
	$(BIN)/mypy

clean:
	rm -rf $(VENV) results site .pytest_cache .mypy_cache .ruff_cache
