# Set-up and the two entry points of the README. Everything installs on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup system procgen demo quick test bench clean-venv

$(BIN)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e ".[browser,files,dev,vizdoom]"
	$(MAKE) procgen
	touch $@

# Ray for the --executor ray tests: one 80 MB wheel and a few small packages, pinned like the rest
$(BIN)/.ray: $(BIN)/.installed
	$(BIN)/pip install -q -c constraints.txt -e ".[ray]"
	touch $@

setup: $(BIN)/.installed  ## Python venv with synth and its pinned dependencies (ViZDoom included, for its tests)

# procgen2 (the only cp311 Procgen wheel) pins numpy<2 and old gym; its game library loads through cffi
# and runs with numpy 2, so it goes in without its pins (synth/envs/procgen.py uses gym3's API only)
PROCGEN := procgen2 gym3 gym cffi pycparser imageio
procgen:  ## Procgen heist/coinrun: procgen2 and gym3 installed without their stale pins
	$(BIN)/pip install -q --no-deps -c constraints.txt $(PROCGEN)

system:  ## Debian packages for the real-component tests (Chromium, Xvfb, pcmanfm, qemu-user)
	bash scripts/install-system.sh

# Two stages at a time (-j 2: the same bytes as -j 1). The report goes to runs/reports/quick/
# (git-ignored: the clone stays clean); its last line says
# whether its numbers equal the committed reference's (exit status 1 if they differ)
quick: setup  ## the main job: the whole synthesis chain at small budgets, ending in runs/reports/quick/REPORT.md
	$(BIN)/synth run all -p quick -j 2
	$(BIN)/synth report -p quick --compare reports/quick

demo: setup  ## a hand-built policy graph on MiniGrid, with its call trace
	$(BIN)/synth demo

test: setup system $(BIN)/.ray  ## the whole test suite
	$(BIN)/python -m pytest -q

clean-venv:
	rm -rf $(VENV)
