# `make run`  — set everything up and run the service on the embedded default (SQLite under ./data).
# `make test` — set everything up for the tests and run the whole suite on SQLite, then the database-facing
#               and end-to-end suites again on PostgreSQL (what CI runs).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# PyTorch comes first and pinned: on these machines torch==2.13.0 is a CPU build on local disk; a looser
# requirement would pull a multi-GB CUDA build from PyPI.
TORCH  := torch==2.13.0
# The browser tests (tests/browser) drive Debian's Chromium through Playwright; Playwright's own browser
# download cannot work here.
CHROMIUM := /usr/bin/chromium
# The suites run on two pytest-xdist workers (the machine's two cores), each test process and the services
# they start on one torch thread: with two threads each, the workers' idle OpenMP threads spin on the other's
# core (the SQLite suite took 9.5 min serially, 9.0 min on two workers at two threads, 5–7 min at one).
PARALLEL := -n 2 --dist worksteal
# Every install is held to constraints.txt: the exact versions of every package the service and its tests were
# last run with, so a machine set up next month gets the same stack (`make constraints` rewrites it).
PIP      := $(BIN)/python -m pip install --quiet -c constraints.txt
TESTENV  := OMP_NUM_THREADS=1

.PHONY: run test bench install install-test chromium clean constraints

run: $(VENV)/.installed
	$(BIN)/irmkg serve

test: $(VENV)/.installed-test chromium
	$(TESTENV) $(BIN)/python -m pytest $(PARALLEL)
	$(TESTENV) tests/postgres.sh $(BIN)/python $(PARALLEL)

chromium:
	@if [ -x $(CHROMIUM) ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing Debian's chromium for the browser tests"; \
		apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null; \
	else \
		echo "NOTE: $(CHROMIUM) is missing and this is not root: the browser tests skip (and fail under CI=true)."; \
		echo "      Install it with: sudo apt-get install chromium"; \
	fi

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml constraints.txt | $(VENV)/bin/python
	$(PIP) $(TORCH)
	$(PIP) -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml constraints.txt $(VENV)/.installed
	$(PIP) -e '.[test]'
	touch $@

$(VENV)/.installed-bench: pyproject.toml constraints.txt $(VENV)/.installed
	$(PIP) -e '.[bench]'
	touch $@

# After a deliberate upgrade (pip install -U … in the test environment, then `make test`): write the versions down.
constraints: $(VENV)/.installed-test
	{ echo "# The exact versions every install is held to (make constraints; pip install -c constraints.txt)."; \
	  $(BIN)/python -m pip freeze --exclude-editable | sed 's/+cpu$$//'; } > constraints.txt

bench: $(VENV)/.installed-bench
	$(BIN)/irmkg bench table3 --json bench/table3.json
	$(BIN)/irmkg bench table3 --holdout objects --json bench/table3_objects.json
	$(BIN)/irmkg bench continual --json bench/continual.json
	$(BIN)/irmkg bench foldin --json bench/foldin.json
	$(BIN)/irmkg bench speed --json bench/speed.json
	$(BIN)/irmkg bench http --json bench/http.json
	$(BIN)/irmkg bench load --json bench/load.json
	$(BIN)/irmkg bench dashboard --json bench/dashboard.json
	$(BIN)/irmkg bench graph --json bench/graph.json

install: $(VENV)/.installed
install-test: $(VENV)/.installed-test

clean:
	rm -rf $(VENV) data
