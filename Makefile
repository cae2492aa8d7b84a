# Set-up and the two entry points of the README. Everything installs on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup system demo quick test bench clean-venv

$(BIN)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e ".[browser,files,dev]"
	touch $@

setup: $(BIN)/.installed  ## Python venv with synth and its pinned dependencies

system:  ## Debian packages for the real-component tests (Chromium, Xvfb, pcmanfm)
	bash scripts/install-system.sh

quick: setup  ## the main job: the whole synthesis chain at small budgets, ending in reports/quick/REPORT.md
	$(BIN)/synth run all -p quick
	$(BIN)/synth report -p quick

demo: setup  ## a hand-built policy graph on MiniGrid, with its call trace
	$(BIN)/synth demo

test: setup system  ## the whole test suite
	$(BIN)/python -m pytest -q

clean-venv:
	rm -rf $(VENV)
