# Two entry points (see README Quickstart): `make run` and `make test`.
# Each creates the virtual environment it needs with the machine's Python 3.11+.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin
# the trailer's install (`make lean`): insd without extras, in a venv of its own, and
# the most it may take (MB, the venv's own pip included; issue 26)
LEAN ?= .venv-lean
LEAN_MAX_MB ?= 150

# the compiled loops' sources: ins.kernels.MODULES (the one list; setup.py reads it too)
# as paths, and the declarations they share
KERNELS := $(patsubst %,%.py,$(subst .,/,$(shell sed -n '/^MODULES = (/,/)/p' ins/kernels.py \
             | grep -o '"[a-z._]*"' | tr -d '"'))) $(wildcard ins/*.pxd)

.PHONY: run test lint bench build lean clean

# every extra and the test tools (dev): what `make run`, `make test` and `make bench` use
$(BIN)/.installed: pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

# the compiled navigation loops (ins.kernels), rebuilt in place when their source changes
$(BIN)/.built: $(BIN)/.installed $(KERNELS)
	$(BIN)/python setup.py --quiet build_ext --inplace
	touch $@

build: $(BIN)/.built

run: $(BIN)/.built
	$(BIN)/insd run

test: $(BIN)/.built
	$(BIN)/ruff check .
	$(BIN)/ruff format --check --quiet .
	$(BIN)/python -m pytest

bench: $(BIN)/.built
	$(BIN)/insd bench

# `pip install insd` as on the trailer (docs/daemon.md): its size, and what takes it
# (build/ goes first: the wheel would take a stale build's files)
lean:
	rm -rf $(LEAN) build
	$(PYTHON) -m venv $(LEAN)
	$(LEAN)/bin/python -m pip install --quiet .
	$(LEAN)/bin/python -I -c "import daq.daemon.service, daq.daemon.fakeboard, daq.web.app"
	@du -sm $(LEAN)/lib/python*/site-packages/* | sort -rn | head -8
	@mb=$$(du -sm $(LEAN) | cut -f1); \
	echo "$$mb MB: the lean install in $(LEAN) (a new venv, its pip included)"; \
	test $$mb -le $(LEAN_MAX_MB) || { echo "more than $(LEAN_MAX_MB) MB" >&2; exit 1; }

clean:
	rm -rf $(VENV) $(LEAN) build *.egg-info ins/*.c ins/*.so hal/sim/*.c hal/sim/*.so hal/*.c hal/*.so
