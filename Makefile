# Two commands on a fresh machine with only Python and make: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: install run test test-slow bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

# The paper's eight cases × DRC, ARC, ARNNC and the baseline on the simulated plant, then Table 3 (table3.md).
# A criterion that fails (exit 1) is a result shown in the table, not a broken command; bad input (2) or an
# error (3) fails make.
run: $(STAMP)
	$(BIN)/rig suite profiles/paper/suite.yaml --jobs 2 || test $$? -eq 1

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

bench: $(STAMP)
	$(BIN)/rig bench

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info
