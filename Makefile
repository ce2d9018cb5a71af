# DPA-ROS: `make run` (the main job) and `make test` (all tests) set everything up themselves.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
# colcon needs setuptools<80 for --symlink-install (setuptools develop mode); the venv pins it.
COLCON_BUILD := colcon build --symlink-install --base-paths src --event-handlers console_stderr- summary-
IN_WORKSPACE := . $(VENV)/bin/activate && . install/setup.bash

.PHONY: setup gl build lint run test test-fast bench clean

setup: $(STAMP) gl

# Rendering (dpa watch, the evaluator's videos, the sim's camera) uses EGL with Mesa's
# software renderer; without it, only rendering is off. Installed here with apt-get where
# this runs as root, otherwise the one command to run is printed.
GL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
gl:
	@missing=$$(for p in $(GL_PACKAGES); do dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing for rendering: $$missing"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing) \
	      || echo "rendering is off until: apt-get install $$missing"; \
	  else echo "rendering is off until: sudo apt-get install $$missing"; fi; \
	fi

# The venv is (re)made whenever it is missing or older than the pinned requirements.
# uv (pinned there too) installs them, several times faster than pip (docs/notes/measurements.md).
# uv reads no pip configuration, so it is given pip's find-links (where a machine keeps wheels
# such as torch's CPU build); pip stays the fallback where uv fails.
FIND_LINKS = $(or $(PIP_FIND_LINKS),$(shell $(PYTHON) -m pip config get global.find-links 2>/dev/null))
# Byte-compiled once here, on every core (pip's own compile step runs on one): where
# PYTHONDONTWRITEBYTECODE is set, Python keeps nothing it compiles, so every process that
# imports torch would compile its ~1,900 modules again. Left out (a third of the bytes): what
# no process here imports, packages' own tests, pip, pygments, docutils, networkx and Ray's
# libraries above its core (RLlib, Data, Train, Tune, LLM, Serve).
# compileall exits 1 for torch's one Python-3.12-only test helper; the rest is compiled.
NOT_IMPORTED := '/(tests|pip|pygments|docutils|networkx)/|/ray/(rllib|data|train|tune|llm|serve)/'
$(STAMP): requirements.txt
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "DPA-ROS needs Python 3.11 or newer")'
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE
	$(VENV)/bin/pip install --quiet --disable-pip-version-check $$(grep '^uv==' requirements.txt)
	$(VENV)/bin/uv pip install --quiet --python $(VENV)/bin/python $(foreach f,$(FIND_LINKS),--find-links $(f)) \
	  -r requirements.txt || $(VENV)/bin/pip install --quiet --disable-pip-version-check --no-compile -r requirements.txt
	$(VENV)/bin/python -m compileall -qq -j 0 -x $(NOT_IMPORTED) $(VENV)/lib || true
	touch $(STAMP)

build: setup
	. $(VENV)/bin/activate && $(COLCON_BUILD)

run: build
	$(IN_WORKSPACE) && dpa run

# ruff (pinned in requirements.txt, configured in ruff.toml): lint rules and the code's format.
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The tests in TEST_WORKERS processes (pytest-xdist), a test file per worker at a time, the
# heaviest files first (conftest.py). Three, on 2 cores, because node start-ups and DDS
# discovery leave cores idle. Each worker keeps to its own slice of the ROS domain ids.
TEST_WORKERS ?= 3

test: lint build
	$(IN_WORKSPACE) && python -m pytest -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

# The tests that start no node and train nothing (the markers: conftest.py), in one process.
test-fast: build
	$(IN_WORKSPACE) && python -m pytest -m "not nodes and not slow"

bench: build
	$(IN_WORKSPACE) && dpa bench

clean:
	rm -rf build install log
