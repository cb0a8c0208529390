# Prudent: `make demo` sets everything up and runs the main job; `make test` runs the tests.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint reproduce-cap-gridworld clean

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) (set PYTHON=...)"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# The CPU build of torch first, pinned, so nothing later pulls a CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

# The main job on its built-in default: the CAP gridworld study at 30 simulations (about a minute
# on two cores; the full study is `make reproduce-cap-gridworld`).
demo: $(STAMP)
	$(BIN)/prudent reproduce cap-gridworld --simulations 30 --out runs/demo-cap-gridworld

reproduce-cap-gridworld: $(STAMP)
	$(BIN)/prudent reproduce cap-gridworld --out runs/cap-gridworld

# One test process per core (pytest-xdist), each with one OpenMP thread, so the suite keeps its
# speed beside a training run. `make test TEST_WORKERS=0` runs it in one process.
TEST_WORKERS ?= auto
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -n $(TEST_WORKERS)

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
