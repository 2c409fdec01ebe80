# The two commands of the README: `make demo` and `make test`.
# Both set up .venv themselves through `make install`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install demo test test-fast lint docs fmus bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@bash .ci/browser
	touch $(STAMP)

demo: install
	$(BIN)/toolbox demo --out studies/out/demo

# pytest exits 5 when it collects no test; that is reported as a failure.
test: install
	@$(BIN)/python -m pytest -q; s=$$?; \
	if [ $$s -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; exit $$s

# every module, without the tests marked slow or compile (pyproject.toml): about a minute
test-fast: install
	@$(BIN)/python -m pytest -q -m "not slow and not compile"; s=$$?; \
	if [ $$s -eq 5 ]; then echo "make test-fast: pytest collected no tests" >&2; exit 1; fi; exit $$s

# the reference: HTML and the docstrings' examples, warnings as errors (CI runs it)
docs: install
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	$(BIN)/python -m sphinx -b html -W --keep-going -q docs docs/_build/html
	$(BIN)/python -m sphinx -b doctest -W --keep-going -q docs docs/_build/doctest

# ruff and mypy, as configured in pyproject.toml (CI runs it)
lint: install
	$(BIN)/python -m pip install --quiet -e '.[lint]'
	$(BIN)/ruff check toolbox studies tests
	$(BIN)/mypy

fmus: install
	$(BIN)/toolbox build-fmus --out fmus

bench: install
	$(BIN)/python -m pip install --quiet -e '.[bench]' || { \
	  $(BIN)/python -m pip install --quiet ompl || echo "ompl did not install: planner.py runs without RRT*"; \
	  $(BIN)/python -m pip install --quiet rotorpy || echo "rotorpy did not install: closed_loop.py runs without its peer"; }
	rm -f studies/out/bench/targets.jsonl
	$(BIN)/python studies/benchmarks/master_overhead.py
	$(BIN)/python studies/benchmarks/plant_step.py
	$(BIN)/python studies/benchmarks/fuzzy_speed.py
	$(BIN)/python studies/benchmarks/planner.py
	$(BIN)/python studies/benchmarks/mission.py
	$(BIN)/python studies/benchmarks/closed_loop.py
	$(BIN)/python studies/benchmarks/loop_montecarlo.py
	$(BIN)/python studies/benchmarks/cvode_accuracy.py || true
	$(BIN)/python studies/benchmarks/table.py

clean:
	rm -rf studies/out fmus/*.fmu fmus/build .pytest_cache docs/_build docs/_inventories
