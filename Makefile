# Two commands on a fresh clone: `make demo` and `make test`. Both create .venv first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: demo test lint venv clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "tricopter needs Python 3.11 or newer, found " + sys.version.split()[0])'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/tricopter run scenarios/hover_pid.toml --out $(OUT)/hover_pid
	$(BIN)/tricopter reproduce jin2017 --out $(OUT)/jin2017
	$(BIN)/tricopter replay $(OUT)/jin2017/adaptive_st --format gif --from-s 119.8 --to-s 121.3 --speed 0.25 --fps 10
	$(BIN)/tricopter reproduce yang2013 --out $(OUT)/yang2013
	$(BIN)/tricopter sweep sweeps/jin2017_robustness.toml --out $(OUT)/jin2017_robustness --n-runs 100 --restart

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples

test: $(STAMP) lint
	$(BIN)/python -m pytest -q -n auto --maxprocesses 4 --dist loadgroup

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache
