# The README names these targets. Each one creates the local .venv it needs; none needs root.
#
# The Python of .venv: the first of python3.12, python3.13 (on PATH, or a pyenv version) that
# runs, else python3.11, else python3: on Python 3.12 and 3.13 pip installs the newest Drake (for
# Python 3.11 the registry's newest is 1.51.1, which never frees a Python LeafSystem: Drake issue
# #22515). Override: make test PYTHON=python3.11
PYENV_ROOT_DIR := $(shell pyenv root 2>/dev/null)
PYTHON_CANDIDATES := python3.12 python3.13 $(sort $(wildcard $(PYENV_ROOT_DIR)/versions/3.12*/bin/python3)) \
	$(sort $(wildcard $(PYENV_ROOT_DIR)/versions/3.13*/bin/python3)) python3.11 python3
ifeq ($(origin PYTHON),undefined)
PYTHON := $(firstword $(foreach p,$(PYTHON_CANDIDATES),$(shell $(p) -c 'import sys; assert (3, 11) <= sys.version_info[:2] < (3, 14)' >/dev/null 2>&1 && echo $(p))))
endif
VENV ?= .venv
# An extra requirement for the venv's install, e.g. DRAKE=drake==1.51.1 (the oldest supported).
DRAKE ?=
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-oldest venv venv-oldest lint format bench clean chromium pictures check-install notebooks docs

$(STAMP): pyproject.toml setup.py
	@test -n "$(PYTHON)" || { echo "make: no Python 3.11 to 3.13 found (set PYTHON=...)"; exit 2; }
	@want=$$($(PYTHON) -c 'import sys; print(sys.version_info[:2])'); \
	have=$$($(BIN)/python -c 'import sys; print(sys.version_info[:2])' 2>/dev/null || true); \
	if [ -n "$$have" ] && [ "$$have" != "$$want" ]; then echo "$(VENV) is Python $$have; remaking it with $(PYTHON)"; \
	  $(PYTHON) -m venv --clear $(VENV); else $(PYTHON) -m venv $(VENV); fi
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]' $(DRAKE)
	@$(BIN)/python -c "import sys, importlib.metadata as m; print('$(VENV): Python %d.%d.%d,' % sys.version_info[:3], 'drake', m.version('drake'))"
	touch $(STAMP)

# The main demonstration: the 2-D task and the 3-D rod task on their default scenarios.
demo: $(STAMP)
	$(BIN)/partial-servo simulate diagrams/point_2d.yaml --out out/point_2d
	$(BIN)/partial-servo simulate diagrams/rod_3d.yaml --out out/rod_3d
	$(BIN)/partial-servo simulate diagrams/rod_3d_fewest_looks.yaml --out out/rod_3d_fewest_looks
	$(BIN)/partial-servo simulate diagrams/point_2d_fewest_looks.yaml --out out/point_2d_fewest_looks
	$(BIN)/partial-servo sweep diagrams/point_2d.yaml --param controller.lam --values 0.05:0.95:0.05 --out out/fig4
	$(BIN)/partial-servo simulate diagrams/rod_insertion.yaml --out out/insertion --record out/insertion/replay.html
	$(BIN)/partial-servo simulate diagrams/rod_insertion_fewest_looks.yaml --out out/insertion_fewest_looks
	$(BIN)/partial-servo analyse diagrams/rod_3d.yaml --compare diagrams/point_2d.yaml --out out/analysis
	$(BIN)/partial-servo simulate diagrams/ibvs_4points.yaml --out out/ibvs_4points
	$(BIN)/partial-servo campaign diagrams/campaigns/rod_3d_policies.yaml --trials 20 --out out/campaign_quick

# The test suite. The browser test runs where Debian's chromium is installed and is skipped,
# with its reason, where it is not (make chromium installs it, as root).
test: $(STAMP)
	$(BIN)/python -m pytest -q

# The suite on the oldest supported pair: Python 3.11 and drake 1.51.1, in .venv-oldest.
OLDEST := VENV=.venv-oldest PYTHON=python3.11 DRAKE=drake==1.51.1
test-oldest:
	$(MAKE) test $(OLDEST)

# The venvs alone (CI makes them one after the other, then runs the two suites side by side).
venv: $(STAMP)
venv-oldest:
	$(MAKE) .venv-oldest/.installed $(OLDEST)

# ruff: the lint rules and the format of [tool.ruff] in pyproject.toml; mypy: the types of the
# modules [tool.mypy] names (the public API's hints).
lint: $(STAMP)
	$(BIN)/ruff check src tests bench
	$(BIN)/ruff format --check src tests bench
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff check --fix src tests bench
	$(BIN)/ruff format src tests bench

# Debian's chromium, for the test that opens the Meshcat replay headless (needs root; CI runs it).
chromium:
	@command -v chromium >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null)

# A user's install: the wheel built from this checkout (pip install ., not editable) in a fresh
# venv, then every subcommand from another working folder, with the models from the installed
# package data (tests/check_install.sh).
check-install:
	PYTHON="$(PYTHON)" bash tests/check_install.sh

bench: $(STAMP)
	$(BIN)/python bench/bench_kinematic.py --out out/bench
	$(BIN)/python bench/bench_batch.py --out out/bench
	$(BIN)/python bench/bench_startup.py --out out/bench
	$(BIN)/python bench/bench_insertion.py --out out/bench
	$(BIN)/python bench/bench_looks.py --out out/bench
	$(BIN)/python bench/bench_ibvs.py --out out/bench
	$(BIN)/python bench/bench_campaign.py --out out/bench
	$(BIN)/python bench/bench_cell_starts.py --out out/bench
	$(BIN)/python bench/bench_floor.py --out out/bench

# Open the notebooks in JupyterLab (the optional [notebooks] extra), bound to this machine only;
# it prints the URL with its token.
NOTEBOOKS_STAMP := $(VENV)/.notebooks-installed
$(NOTEBOOKS_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,notebooks]'
	touch $(NOTEBOOKS_STAMP)

notebooks: $(NOTEBOOKS_STAMP)
	$(BIN)/jupyter lab --ip=127.0.0.1 --no-browser notebooks/

# The documentation site (Sphinx; the optional [docs] extra) into out/docs/index.html: the README
# and docs/*.md, the notebooks (not executed), the API reference and the scenario reference
# generated from the code. Warnings are errors; out/docs is made afresh, so that every page is
# read again and no warning of an earlier build is hidden.
DOCS_STAMP := $(VENV)/.docs-installed
$(DOCS_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[docs]' $(DRAKE)
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	rm -rf out/docs
	$(BIN)/python -m sphinx -W --keep-going -b html -d out/docs/.doctrees docs out/docs
	@echo "make docs: out/docs/index.html"

# The diagrams' pictures in diagrams/*.svg (needs Graphviz's dot: Debian's graphviz).
pictures: $(STAMP)
	@command -v dot >/dev/null || { echo "make pictures: Graphviz's dot is not installed (Debian: apt install graphviz)"; exit 2; }
	for f in point_2d rod_3d stereo_occluded rod_insertion; do $(BIN)/partial-servo draw diagrams/$$f.yaml --out diagrams/$$f.svg; done

clean:
	rm -rf out .pytest_cache
