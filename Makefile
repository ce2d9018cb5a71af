# DPA-ROS: `make run` (the main job) and `make test` (all tests) set everything up themselves.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
# colcon needs setuptools<80 for --symlink-install (setuptools develop mode); the venv pins it.
COLCON_BUILD := colcon build --symlink-install --base-paths src --event-handlers console_stderr- summary-
IN_WORKSPACE := . $(VENV)/bin/activate && . install/setup.bash

.PHONY: setup build lint run test bench clean

setup: $(STAMP)

# The venv is (re)made whenever it is missing or older than the pinned requirements.
# Byte-compiled once here, on every core (pip's own compile step runs on one): where
# PYTHONDONTWRITEBYTECODE is set, as on these machines, Python keeps nothing it compiles, so
# every process that imports torch would compile ~1,900 modules again (import torch + Adam:
# 18.6 s without the .pyc files, 5.2 s with, beside two training runs). compileall exits 1
# for torch's one Python-3.12-only test helper; the rest is compiled.
$(STAMP): requirements.txt
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "DPA-ROS needs Python 3.11 or newer")'
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE
	$(VENV)/bin/pip install --quiet --disable-pip-version-check --no-compile -r requirements.txt
	$(VENV)/bin/python -m compileall -qq -j 0 $(VENV)/lib || true
	touch $(STAMP)

build: setup
	. $(VENV)/bin/activate && $(COLCON_BUILD)

run: build
	$(IN_WORKSPACE) && dpa run

# ruff (pinned in requirements.txt, configured in ruff.toml): lint rules and the code's format.
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The tests in TEST_WORKERS processes (pytest-xdist), a test file per worker at a time: most
# tests wait on node start-up and DDS, so two workers share the cores well. Each worker keeps
# to its own slice of the ROS domain ids (conftest.py).
TEST_WORKERS ?= 2

test: lint build
	$(IN_WORKSPACE) && python -m pytest -n $(TEST_WORKERS) --dist loadfile

bench: build
	$(IN_WORKSPACE) && dpa bench

clean:
	rm -rf build install log
