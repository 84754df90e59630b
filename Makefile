# The two commands of the README: `make demo` and `make test`. Both set everything up first.
PYTHON ?= python3.11
VENV ?= .venv
# A second venv with sysid's dependencies only (no ROS 2 wheels), for `make test-unit`.
UNIT_VENV ?= .venv-unit
OUT ?= out/demo
PY := $(VENV)/bin/python
PREFIX := $(abspath $(VENV))
# pytest-xdist workers of make test's unit tests (CPU-bound: one per core) and of its node and
# slow tests (each holds a ROS domain id of its own, tests/conftest.py; their nodes wait for
# discovery and for their plants' real-time pace, so a third worker fills those waits:
# 5 instead of 6 minutes here). make test TEST_WORKERS=0 NODE_TEST_WORKERS=0 runs everything
# one after another in one process. Idle workers take tests queued for the others (--dist
# worksteal), so a long test at the end does not hold the rest behind a busy worker.
TEST_WORKERS ?= 2
NODE_TEST_WORKERS ?= 3

# Keep DDS on loopback; a domain id of this run's own (override: make test ROS_DOMAIN_ID=7).
export AMENT_PREFIX_PATH := $(PREFIX)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
ROS_DOMAIN_ID ?= $(shell $(PYTHON) -c 'import os; print(os.getpid() % 90 + 5)')
export ROS_DOMAIN_ID

.PHONY: setup install lint docs test test-unit checks-and-install soak fuzz demo bags clean bench test-browser

setup: $(VENV)/.deps-installed

# The pinned requirements go in with uv (pinned here, bootstrapped with pip): it fetches and
# unpacks wheels in parallel, 10 s instead of pip's 2 to 3 minutes for the two venvs here.
UV_VERSION := 0.13.15
UV_INSTALL = $(1)/bin/python -m pip install --quiet uv==$(UV_VERSION) && \
	$(1)/bin/uv pip install --quiet --python $(1)/bin/python $(2) -c constraints.txt

$(VENV)/.deps-installed: requirements.txt constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(call UV_INSTALL,$(VENV),-r requirements.txt)
	touch $@

# The install colcon does for an ament_python package: executables in lib/estimation_nodes,
# the ament index marker, package.xml, config/ and launch/ in share/.
install: setup
	$(PY) setup.py --quiet build --build-base build install --prefix $(PREFIX) \
	    --single-version-externally-managed --record build/install-record.txt

# Style (ruff: pycodestyle, pyflakes, pydocstyle numpy, import order) and mypy --strict.
lint: setup
	$(VENV)/bin/ruff check sysid estimation_nodes tests launch docs
	$(VENV)/bin/mypy

# The ROS-free tests, in a venv without rclpy: sysid must not need ROS.
$(UNIT_VENV)/.deps-installed: requirements-unit.txt constraints.txt
	$(PYTHON) -m venv $(UNIT_VENV)
	$(call UV_INSTALL,$(UNIT_VENV),-r requirements-unit.txt)
	touch $@

test-unit: $(UNIT_VENV)/.deps-installed
	$(UNIT_VENV)/bin/python -c 'import importlib.util as u, sys; \
	    sys.exit("rclpy is installed in $(UNIT_VENV)" if u.find_spec("rclpy") else 0)'
	$(UNIT_VENV)/bin/python -m pytest tests/sysid -m 'not slow and not browser and not soak' -q \
	    -n $(TEST_WORKERS) --dist worksteal

# The fuzz suite with 2000 new cases per reader each run (make test runs the same 100 each
# time, in test-unit: tests/conftest.py's hypothesis profile 'fixed').
fuzz: $(UNIT_VENV)/.deps-installed
	SYSID_FUZZ_EXAMPLES=2000 SYSID_FUZZ_PROFILE=explore $(UNIT_VENV)/bin/python -m pytest tests/sysid/fuzz -q

# The manual (docs/, Sphinx): warnings are errors, the API pages import sysid and the nodes,
# then every internal link and anchor of the built pages must resolve (no network needed).
docs: setup
	$(PY) -m sphinx -b html -E -W --keep-going -q docs docs/_build/html
	$(PY) docs/check_links.py docs/_build/html

# Everything, each test once: the checks and the manual (make docs), the ROS-free tests without
# ROS (test-unit), then what test-unit leaves out (node tests over DDS, and the slow tests)
# with ROS. The unit tests run beside lint, the manual and the install (one after another:
# the manual imports the package), each side's output printed whole when it ends.
test:
	$(MAKE) --no-print-directory -j2 --output-sync=target test-unit checks-and-install
	$(PY) -m pytest tests -m '(ros or slow) and not soak' -n $(NODE_TEST_WORKERS) \
	    --dist worksteal

checks-and-install:
	$(MAKE) --no-print-directory -j1 lint docs install

# The long runs at load (a 60 s flood of the kalman node): CI runs them after make test.
soak: install
	$(PY) -m pytest tests -m soak -q

# sysid report in a real browser (not part of `make test`): installs Debian's chromium with
# apt-get (root), opens the report of bags/fopdt_prbs headless, checks the console and the
# screenshot's pixels.
test-browser: setup
	command -v chromium >/dev/null || (apt-get update && apt-get install -y chromium)
	$(PY) -m pytest tests/sysid/test_report.py -m browser -q -p no:cacheprovider

demo: install
	$(VENV)/lib/estimation_nodes/demo --out $(OUT)

clean:
	rm -rf build $(VENV) $(UNIT_VENV) *.egg-info out docs/_build

# The sample bags of bags/, made by the package's own plant and record nodes.
BAG_RUN = $(VENV)/lib/estimation_nodes
bags: install
	rm -rf bags/fopdt_prbs bags/tank_step
	$(BAG_RUN)/record --ros-args -p output:=bags/fopdt_prbs \
	    -p 'topics:=[plant/input, plant/measurement]' -p max_messages:=8000 & \
	$(BAG_RUN)/plant --ros-args --params-file config/plant_fopdt.yaml -p samples:=4000 \
	    -p real_time_factor:=50.0 -p wait_for_subscribers:=1 && wait
	$(BAG_RUN)/record --ros-args -p output:=bags/tank_step -p max_messages:=1800 & \
	$(BAG_RUN)/plant --ros-args --params-file config/plant.yaml -p samples:=600 \
	    -p real_time_factor:=50.0 -p wait_for_subscribers:=1 -p wait_for_state_subscribers:=1 \
	    -p excitation.type:=step \
	    -p excitation.level:=0.0 -p excitation.amplitude:=10.0 -p excitation.step_time:=5.0 \
	    && wait

# Benchmarks against their baselines (bench/; not part of `make test`): about 30 to 35 minutes on
# two cores, every DDS run on loopback in domain BENCH_DOMAIN; writes BENCHMARKS.md.
BENCH_DOMAIN ?= 71
$(VENV)/.bench-installed: requirements-bench.txt constraints.txt
	$(call UV_INSTALL,$(VENV),-r requirements-bench.txt)
	touch $@

bench: install $(VENV)/.bench-installed
	cd bench && ROS_DOMAIN_ID=$(BENCH_DOMAIN) $(abspath $(PY)) run_all.py
