# tacplan: the two commands a new user types are `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: run test bench lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Installs (or refreshes) the runtime package; the stamp follows pyproject.toml.
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@ $(VENV)/.installed

# The main job: the layered stack (D* Lite + M3 + MPC gate) in the dark on the simulated
# DHS figure-8, then the map it learned, drawn and exported for Nav2.
RUN_STEM := $(OUT)/run/figure8-layered-dstar-dark-s0
run: $(VENV)/.installed
	$(BIN)/tacplan run --policy layered-dstar --lighting dark --png --out $(OUT)/run
	$(BIN)/tacplan map from-log $(RUN_STEM).mcap --out $(RUN_STEM).map.npz
	$(BIN)/tacplan map show $(RUN_STEM).map.npz --png $(RUN_STEM).map.png
	$(BIN)/tacplan map convert $(RUN_STEM).map.npz $(RUN_STEM).map.yaml

test: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -n 2 --dist loadfile

bench: $(VENV)/.installed-dev
	@for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
