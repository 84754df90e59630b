# The two commands of the README: `make demo` and `make test`. Both set everything up first.
PYTHON ?= python3.11
VENV ?= .venv
OUT ?= out/demo
PY := $(VENV)/bin/python
PREFIX := $(abspath $(VENV))

# Keep DDS on loopback; a domain id of this run's own (override: make test ROS_DOMAIN_ID=7).
export AMENT_PREFIX_PATH := $(PREFIX)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
ROS_DOMAIN_ID ?= $(shell $(PYTHON) -c 'import os; print(os.getpid() % 90 + 5)')
export ROS_DOMAIN_ID

.PHONY: setup install test demo clean

setup: $(VENV)/.deps-installed

$(VENV)/.deps-installed: requirements.txt constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements.txt -c constraints.txt
	touch $@

# The install colcon does for an ament_python package: executables in lib/estimation_nodes,
# the ament index marker, package.xml, config/ and launch/ in share/.
install: setup
	$(PY) setup.py --quiet build --build-base build install --prefix $(PREFIX) \
	    --single-version-externally-managed --record build/install-record.txt 2>/dev/null

test: install
	$(PY) -m pytest tests

demo: install
	$(VENV)/lib/estimation_nodes/demo --out $(OUT)

clean:
	rm -rf build $(VENV) *.egg-info out
