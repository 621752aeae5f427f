# pegbot: `make demo` runs the mission in simulation; `make test` runs lint and tests.
# Both create a venv and install the package into it when it is not there.
#   make test                          # python3, in .venv
#   make test PYTHON=python3.13        # any interpreter (name or path), in .venv-3.13
#   make test PYTHON=... VENV=DIR      # that interpreter, in DIR
#   make test PYTEST_ARGS=             # the tests in one process (default: one per core, up to 4)
PYTHON ?= python3
# pytest-xdist: a test file's tests run in one process (they share its module fixtures)
PYTEST_ARGS ?= -n auto --maxprocesses 4 --dist loadfile
# The interpreter's own path. A pyenv shim that runs only when its version is selected
# (python3.13 beside a global 3.11) is resolved through `pyenv whence`.
PYTHON_EXE := $(shell $(PYTHON) -c 'import sys; print(sys.executable)' 2>/dev/null || \
	{ v=$$(pyenv whence $(PYTHON) 2>/dev/null | tail -n 1); \
	  [ -n "$$v" ] && PYENV_VERSION=$$v pyenv which $(PYTHON) 2>/dev/null; })
PY_VERSION := $(shell '$(PYTHON_EXE)' -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)
ifeq ($(origin PYTHON),file)
VENV ?= .venv
else
VENV ?= .venv-$(PY_VERSION)
endif
BIN := $(VENV)/bin
STAMP := $(VENV)/.pegbot-installed

.PHONY: demo test lint bench clean

# the demo needs pegbot alone; the tests and benchmarks its test extra too
DEMO_STAMP := $(VENV)/.pegbot-demo-installed

$(VENV)/.python-checked:
	@test -n "$(PY_VERSION)" || { echo "make: PYTHON=$(PYTHON) is not a Python interpreter here" >&2; exit 2; }
	@'$(PYTHON_EXE)' -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
		{ echo "make: PYTHON=$(PYTHON) is Python $(PY_VERSION); pegbot needs 3.11 or newer" >&2; exit 2; }
	test -x $(BIN)/python || '$(PYTHON_EXE)' -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	touch $@

$(STAMP): pyproject.toml $(VENV)/.python-checked
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

$(DEMO_STAMP): pyproject.toml $(VENV)/.python-checked
	$(BIN)/python -m pip install --quiet -e .
	touch $(DEMO_STAMP)

demo: $(DEMO_STAMP)
	$(BIN)/pegbot demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	$(BIN)/python -m benchmarks.kinematics
	$(BIN)/python -m benchmarks.planning
	$(BIN)/python -m benchmarks.perception
	$(BIN)/python -m benchmarks.station
	$(BIN)/python -m benchmarks.io
	$(BIN)/python -m benchmarks.firmware
	$(BIN)/python -m benchmarks.recording
	$(BIN)/python -m benchmarks.tracking
	$(BIN)/python -m benchmarks.droop
	$(BIN)/python -m benchmarks.monocular
	$(BIN)/python -m benchmarks.sweep
	$(BIN)/python -m benchmarks.gate

clean:
	rm -rf .venv .venv-* out build *.egg-info
