# pegbot: `make demo` runs the mission in simulation; `make test` runs lint and tests.
# Both create .venv with python3 -m venv and install the package when it is not there.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.pegbot-installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pegbot demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m benchmarks.kinematics
	$(BIN)/python -m benchmarks.planning
	$(BIN)/python -m benchmarks.perception
	$(BIN)/python -m benchmarks.station
	$(BIN)/python -m benchmarks.io
	$(BIN)/python -m benchmarks.firmware

clean:
	rm -rf $(VENV) out build *.egg-info
