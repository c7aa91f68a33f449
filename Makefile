# The README names these targets. Each one creates the local .venv it needs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench notebooks clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

# The main demonstration: the 2-D task and the 3-D rod task on their default scenarios.
demo: $(STAMP)
	$(BIN)/partial-servo simulate diagrams/point_2d.yaml --out out/point_2d
	$(BIN)/partial-servo simulate diagrams/rod_3d.yaml --out out/rod_3d
	$(BIN)/partial-servo sweep diagrams/point_2d.yaml --param lam --values 0.05:0.95:0.05 --out out/fig4

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python bench/bench_kinematic.py --out out/bench

clean:
	rm -rf out .pytest_cache
