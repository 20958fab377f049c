# Two entry points (see README Quickstart): `make run` and `make test`.
# Each creates the virtual environment it needs with the machine's Python 3.11+.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin

# the compiled loops' sources: ins.kernels.MODULES (the one list; setup.py reads it too)
# as paths, and the declarations they share
KERNELS := $(patsubst %,%.py,$(subst .,/,$(shell sed -n '/^MODULES = (/,/)/p' ins/kernels.py \
             | grep -o '"[a-z._]*"' | tr -d '"'))) $(wildcard ins/*.pxd)

.PHONY: run test lint bench build clean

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
	$(BIN)/python -m pytest

bench: $(BIN)/.built
	$(BIN)/insd bench

clean:
	rm -rf $(VENV) build *.egg-info ins/*.c ins/*.so hal/sim/*.c hal/sim/*.so hal/*.c hal/*.so
