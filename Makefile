# Two commands on a fresh machine with only Python and make: `make run` and `make test`.
SHELL  := /bin/bash
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
PIP    := $(BIN)/python -m pip install --quiet --disable-pip-version-check

.PHONY: install run test test-fast test-slow test-can lint format bench docs example wheel-check clean

# What running needs: the rig (editable: rig/, drivers/, controllers/ and profiles/ mapped into the one package
# `rig`) and its dependencies, the numba kernels compiled now (the first run compiles nothing). `make run` needs no
# more; the test and lint tools and the example plugins (examples/, installed as a user installs a package) come
# with the stamp below, for make test, make lint and the rest.
RUN_STAMP := $(VENV)/.installed-run-stamp
$(RUN_STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(PIP) --upgrade pip
	$(PIP) -e .
	$(BIN)/python -m rig.run.warm
	touch $(RUN_STAMP)

$(STAMP): $(RUN_STAMP) pyproject.toml examples/pyproject.toml $(wildcard examples/rig_examples/*.py)
	$(PIP) -e '.[test,lint]'
	$(PIP) --force-reinstall --no-deps ./examples
	touch $(STAMP)

install: $(STAMP)

# The paper's eight cases × DRC, ARC, ARNNC, arnnc_plus and the baseline on the simulated plant, then Table 3 (table3.md)
# and one page of it all (report.html, its path the last line). Writes ~290 MB under logs/ (the signals of 40 runs):
# Rerun recordings are opt-in for suites (RERUN=save: ~1.2 GB). A criterion that fails (exit 1) is a result shown in
# the table, not a broken command; bad input (2) or an error (3) fails make.
RERUN ?= off
RUN_OUT_NOW := logs/paper-$(shell date -u +%Y%m%dT%H%M%SZ)
RUN_OUT ?= $(RUN_OUT_NOW)
run: $(RUN_STAMP)
	$(BIN)/rig suite profiles/paper/suite.yaml --jobs 2 --rerun $(RERUN) --out $(RUN_OUT) || test $$? -eq 1
	$(BIN)/rig report $(RUN_OUT) > /dev/null
	@echo "open: $(RUN_OUT)/report.html"

# Every test but the slow ones, on every CPU (pytest-xdist); the real-time and signal tests one at a time on one
# worker (conftest.py). test-fast leaves out the tests whose subject is a process boundary or the wall clock
# (@pytest.mark.system): the loop a developer runs. TEST_WORKERS=0 runs them in this one process.
TEST_WORKERS ?= auto
XDIST := -n $(TEST_WORKERS) --dist loadgroup
test: $(STAMP)
	$(BIN)/pytest -q -m "not slow" $(XDIST)

test-fast: $(STAMP)
	$(BIN)/pytest -q -m "not slow and not system" $(XDIST)

test-slow: $(STAMP)
	$(BIN)/pytest -q -m slow

# The tests that need a real kernel CAN stack (pytest -m kernel_can), in a QEMU guest of Debian's stock kernel with
# vcan0 and vcan1: the rig and rig daq-emulator in two processes, candump/cangen/ip link interop. Installs
# qemu-system-x86, busybox-static and can-utils from Debian's packages (root); kernel and initramfs cached in
# ~/.cache/rig-kernel-can. Log: logs/test-can.log. Where the guest cannot be had (not Linux x86_64, no apt-get, not
# root, no network for apt, no boot) it says why in one line and exits 0; otherwise it exits with the tests' status.
test-can: $(STAMP)
	scripts/kernel_can/run-test-can.sh

# ruff (lint and format check), the design contracts (import-linter) and a type check of the whole package (mypy). The
# last two run on the package as it installs (drivers/, controllers/ and profiles/ mapped into rig: no static tool
# follows setuptools' package-dir), staged under build/lint; mypy's paths are mapped back to the checkout's.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python scripts/stage_package.py build/lint
	cd build/lint && PYTHONPATH=. ../../$(BIN)/lint-imports --config ../../pyproject.toml
	cd build/lint && ../../$(BIN)/mypy --config-file ../../pyproject.toml 2>&1 \
		| sed -e 's#^rig/drivers/#drivers/#' -e 's#^rig/controllers/#controllers/#'; exit $${PIPESTATUS[0]}

format: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# The plugin path as a user walks it: the example controller and backend, checked, then a run with both.
example: $(STAMP)
	$(BIN)/rig list | grep -E "state_feedback|linear_cylinder"
	$(BIN)/rig check controller state_feedback
	$(BIN)/rig check backend linear_cylinder
	$(BIN)/rig run examples/profiles/example.yaml --rerun off --out logs/example-$$(date +%s)

bench: $(STAMP)
	$(BIN)/rig bench

# The reference as a site, every link and anchor checked (the tests build it too): open build/site/index.html
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet
	@echo "open: build/site/index.html"

# The wheel and sdist as users get them: built, installed into a fresh venv outside the checkout, and run there.
wheel-check: $(STAMP)
	scripts/wheel_check.sh $(BIN)/python

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis .mypy_cache .ruff_cache build dist *.egg-info examples/*.egg-info examples/build
