# The README names these targets. Each one creates the local .venv it needs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean chromium pictures check-install notebooks

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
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

# Debian's chromium, for the test that opens the Meshcat replay headless (needs root, as on
# these machines and in CI).
chromium:
	@command -v chromium >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null)

test: $(STAMP) chromium
	$(BIN)/python -m pytest -q

# A user's install: pip install . (not editable) into a fresh venv, then every scenario for a few
# steps from another working directory. (setuptools builds in build/; a stale one would leak
# removed modules into the wheel, so it is cleared before and after.)
check-install:
	@set -e; repo=$$(pwd); tmp=$$(mktemp -d); \
	rm -rf build; $(PYTHON) -m venv $$tmp/venv; $$tmp/venv/bin/pip install --quiet "$$repo"; rm -rf build; \
	cd $$tmp; for path in $$repo/diagrams/*.yaml; do f=$$(basename $$path .yaml); \
	  $$tmp/venv/bin/partial-servo simulate $$path --set stop.max_steps=3 --out $$tmp/out/$$f; \
	  test -s $$tmp/out/$$f/summary.json; done; \
	echo "check-install: the installed package ran every scenario from $$tmp"; rm -rf $$tmp

bench: $(STAMP)
	$(BIN)/python bench/bench_kinematic.py --out out/bench
	$(BIN)/python bench/bench_batch.py --out out/bench
	$(BIN)/python bench/bench_startup.py --out out/bench
	$(BIN)/python bench/bench_insertion.py --out out/bench
	$(BIN)/python bench/bench_looks.py --out out/bench
	$(BIN)/python bench/bench_ibvs.py --out out/bench
	$(BIN)/python bench/bench_campaign.py --out out/bench
	$(BIN)/python bench/bench_cell_starts.py --out out/bench

# Open the notebooks in JupyterLab (the optional [notebooks] extra), bound to this machine only;
# it prints the URL with its token.
NOTEBOOKS_STAMP := $(VENV)/.notebooks-installed
$(NOTEBOOKS_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,notebooks]'
	touch $(NOTEBOOKS_STAMP)

notebooks: $(NOTEBOOKS_STAMP)
	$(BIN)/jupyter lab --ip=127.0.0.1 --no-browser notebooks/

# The diagrams' pictures in diagrams/*.svg (needs Debian's graphviz for dot).
pictures: $(STAMP)
	@command -v dot >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq graphviz >/dev/null)
	for f in point_2d rod_3d stereo_occluded rod_insertion; do $(BIN)/partial-servo draw diagrams/$$f.yaml --out diagrams/$$f.svg; done

clean:
	rm -rf out .pytest_cache
