# One command each for a fresh machine: `make run` starts the workbench, `make test` runs the tests.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench mutate chromium clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install -q -e '.[test]'
	$(BIN)/workbench warmup
	touch $(STAMP)

# Debian's Chromium for the browser test (test tools cannot download their own browsers here).
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = "0" ]; then apt-get update -q && apt-get install -y -q chromium; \
	  else sudo apt-get update -q && sudo apt-get install -y -q chromium; fi; }

run: $(STAMP)
	$(BIN)/workbench serve

# Both cores, one test module per worker at a time (module-scoped servers and browsers stay on one worker).
test: $(STAMP) chromium
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python bench/bench_pipeline.py --hour

# Mutation testing of the core packages (cosmic-ray; bench/mutate.toml, report in build/mutate/). Not in .ci/run:
# every mutant takes hours on 2 cores, so e.g. `make mutate MUTATE_ARGS="--sample 12"` (seeded sample per package).
MUTATE_ARGS ?= --sample 10
mutate: $(STAMP)
	$(BIN)/pip install -q -e '.[mutate]'
	nice -n 10 $(BIN)/python bench/mutate.py $(MUTATE_ARGS)

clean:
	rm -rf $(VENV)
