# Everything a fresh machine with python3 and pip needs: `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
OUT    ?= out
# every dependency, direct and transitive, pinned for Python 3.11 (`make lock` refreshes it)
LOCK    = requirements/lock-py311.txt
EXTRAS  = dev,all,docs
# the newest release of every dependency, for `make test-latest`
VENV_LATEST ?= .venv-latest

.PHONY: run test lint slow bench clean venv lock test-latest docs

# The tested versions: pip, setuptools and wheel from the lock, then the package (editable,
# built with the pinned setuptools) and everything it needs, each at its locked version.
$(BIN)/.installed: pyproject.toml $(LOCK)
	PYTHON=$(PYTHON) requirements/lock.sh check
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade -c $(LOCK) pip setuptools wheel
	$(BIN)/python -m pip install --quiet --no-build-isolation -c $(LOCK) -e '.[$(EXTRAS)]'
	$(BIN)/python -m pip check
	touch $@

venv: $(BIN)/.installed

## Rewrite $(LOCK) from the newest releases that pyproject.toml admits (a throw-away venv)
lock:
	PYTHON=$(PYTHON) requirements/lock.sh refresh

## The paper's scenario (paper mode and exact mode), figures and summary in $(OUT)/
run: venv
	$(BIN)/tetherbar paper --out $(OUT)

## The test suite (without the `slow` sweeps)
test: venv
	$(BIN)/python -m pytest -q -n 2 -m "not slow"

## The test suite against the newest release of every dependency, in $(VENV_LATEST)/
test-latest:
	$(PYTHON) -m venv $(VENV_LATEST)
	$(VENV_LATEST)/bin/python -m pip install --quiet --upgrade pip setuptools wheel
	$(VENV_LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager \
	    -e '.[$(EXTRAS)]'
	@echo "versions that differ from $(LOCK):"
	@PYTHON=$(PYTHON) requirements/lock.sh diff $(VENV_LATEST)
	$(VENV_LATEST)/bin/python -m pytest -q -n 2 -m "not slow" -p no:cacheprovider

slow: venv
	$(BIN)/python -m pytest -q -m slow

lint: venv
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples
	$(BIN)/mypy src

bench: venv
	$(BIN)/python benchmarks/run_all.py

## The documentation site, built with --strict into build/site/ (the maths checked in Chromium)
docs: venv
	PYTHON=$(BIN)/python docs/build.sh --check-math

clean:
	rm -rf $(VENV) $(VENV_LATEST) $(OUT) .pytest_cache .mypy_cache .ruff_cache
