# Fresh machine:  `make demo` (venv + install + one demo episode)  ·  `make test`
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
BASE    = $(VENV)/.installed-base
TESTENV = $(VENV)/.installed-test

.PHONY: demo test test-slow test-all faults soak bench bench-smoke lint docs sample-logs gallery clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# The default install: no torch, no transformers. An editable install leaves our sources
# uncompiled (a wheel's install compiles them): compileall does it once here, so that no
# command compiles them again on every run where PYTHONDONTWRITEBYTECODE is set.
$(BASE): $(BIN)/python pyproject.toml
	$(BIN)/pip install -q -e .
	$(BIN)/python -m compileall -q owmm_logs owmm_cli recorders replayers
	touch $(BASE)

# Tests also cover the `hf` backend and run a real `transformers serve` (extra `serving`):
# torch first, pinned to the CPU build, so that the
# extra resolves to it instead of pulling a multi-GB CUDA build.
$(TESTENV): $(BASE)
	$(BIN)/pip install -q "torch==2.13.0" || echo "torch==2.13.0 unavailable: the hf tests will skip"
	$(BIN)/pip install -q -e ".[dev,hf,ray,foxglove,serving,docs]"
	touch $(TESTENV)

demo: $(BASE)
	$(BIN)/owmm demo -o out/demo

test: $(TESTENV)
	$(BIN)/python -m pytest -q

# The long ones: the benchmark-validity protocol, 20 oracle episodes at 512² (CI runs these too).
test-slow: $(TESTENV)
	$(BIN)/python -m pytest -q -m slow

# The fault-injection suite alone (it also runs in `make test`).
faults: $(TESTENV)
	$(BIN)/python -m pytest -q -m faults

# Random kills and damage for 10 minutes (not CI): prints counts that must be 0.
soak: $(TESTENV)
	$(BIN)/python bench/soak.py --minutes 10

test-all: $(TESTENV)
	$(BIN)/python -m pytest -q -m ""

bench: $(TESTENV)
	$(BIN)/python bench/run_all.py

# Every benchmark on a tiny input: that each runs and prints its figures (CI runs this).
bench-smoke: $(TESTENV)
	$(BIN)/python bench/run_all.py --smoke

# ruff, and mypy: strict on the core library, its defaults on the rest. Zero findings.
lint: $(TESTENV)
	$(BIN)/ruff check .
	$(BIN)/mypy --strict owmm_logs
	$(BIN)/mypy owmm_cli recorders replayers bench tests

# The API reference from the docstrings, with the design notes and docs/library.md
# (mkdocs.yml), into build/docs; any warning (a broken link, a docstring that does not
# render) fails it.
docs: $(TESTENV)
	$(BIN)/mkdocs build --strict

sample-logs: $(BASE)
	$(BIN)/owmm demo -o sample_logs --name demo_episode --rgb-format jpeg

# The README's gallery: 8 test-split episodes' head-camera frames with their boxes, and
# the scene frames their searches retrieve.
gallery: $(BASE)
	$(BIN)/python -m recorders.pybullet_fetch.gallery docs/gallery.png

clean:
	rm -rf $(VENV) out build *.egg-info
