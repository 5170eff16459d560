# metro — quick start: `make demo` (the main job) and `make test`.
# Both bootstrap .venv on first use (tools/setup.sh).

VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.metro-installed
export MPLBACKEND := Agg

.PHONY: demo test test-all tour bench lint docs setup clean

setup: $(STAMP)

$(STAMP): pyproject.toml tools/setup.sh
	bash tools/setup.sh $(VENV)
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/metro demo --out out/demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(PY) -m pytest -n auto -m "not slow" -q --durations=15

# the README's CLI tour as written, twice, in a fresh copy of the repository (CI runs it)
tour: $(STAMP)
	$(PY) tools/readme_tour.py

test-all: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

# every benchmark, each goal beside its baseline in the same run; the README's goals table is
# rewritten from this run (benchmarks/run.py --readme)
bench: $(STAMP)
	$(PY) benchmarks/run.py --readme

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

docs: $(STAMP)
	$(PY) tools/gen_cli_docs.py

clean:
	rm -rf out .pytest_cache build *.egg-info
