# flapfsi: make run (hover scenario) and make test (whole suite, its tests spread over the cores) on a
# fresh machine with Python 3.11+.
# The first interpreter that runs and is 3.11 or newer (pyenv shims may exist yet not run).
PYTHON ?= $(shell for p in python3 python3.13 python3.12 python3.11; do $$p -c 'import sys; sys.exit(sys.version_info < (3, 11))' >/dev/null 2>&1 && { echo $$p; break; }; done)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.flapfsi-installed

.PHONY: run test fmus docs bench clean

run: fmus
	$(BIN)/flapfsi run scenarios/hover.toml
	@$(BIN)/flapfsi plot runs/hover > /dev/null && echo "  figures: runs/hover/figures/*.png (and .csv of their data); compare runs with" \
	  "$(BIN)/flapfsi plot runs/hover runs/OTHER, spanwise loads with $(BIN)/flapfsi plot --spanwise RUN (docs/figures.md)"

# The suite and the documentation write the bytecode of the extras they import into .venv once,
# even where PYTHONDONTWRITEBYTECODE is set (their processes compiled it again each time).
test: fmus
	$(BIN)/ruff check .
	$(BIN)/python -m tests.layers
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n auto --dist loadgroup --durations=10

fmus: $(STAMP)
	@# The project's own modules compiled here as uv compiles the packages': where Python writes no
	@# bytecode (PYTHONDONTWRITEBYTECODE, a read-only clone) every command compiled them again (~0.1 s).
	$(BIN)/python -m compileall -q -j 0 flapfsi fmus orchestrator
	$(BIN)/flapfsi build

# The documentation site (Sphinx: the API from its docstrings, docs/*.md, the examples' gallery run
# as written, from scratch: about two minutes) in build/docs/index.html.
docs: fmus
	rm -rf docs/gallery build/docs
	PYTHONDONTWRITEBYTECODE= $(BIN)/sphinx-build -W --keep-going -E -q -b html docs build/docs
	@echo "  documentation: build/docs/index.html"

# Timings for docs/benchmarks.md (about 40 minutes: the 1,000-case sweep and make test on a fresh
# clone take most of it); the last table is issue 29's five figures against their targets.
bench: fmus
	$(BIN)/python benchmarks/whole_process.py
	$(BIN)/python benchmarks/hover_speed.py
	$(BIN)/python benchmarks/limit.py
	$(BIN)/python benchmarks/step_cost.py
	$(BIN)/python benchmarks/scaling.py
	$(BIN)/python benchmarks/studies.py --skip-lhs
	$(BIN)/python benchmarks/targets.py

$(STAMP): pyproject.toml
	@test -n "$(PYTHON)" || { echo "flapfsi needs Python 3.11 or newer: run make PYTHON=/path/to/python3.11"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	@# uv (from PyPI) installs the same packages as pip in under half the time (22 s here against
	@# 56 s: downloads and bytecode compilation in parallel); pip where uv cannot be had. What the
	@# commands import is compiled to bytecode here (--compile-bytecode compiles the whole
	@# environment); the test and documentation extras (pterasoftware's vtk, OpenGL, pandas, numba:
	@# 5,700 more files, of which the suite imports a quarter) as they are first imported: 6 s less here.
	if $(BIN)/python -m pip install --quiet --disable-pip-version-check uv; then \
	  $(BIN)/python -m uv pip install --quiet --compile-bytecode --python $(BIN)/python -e . && \
	  $(BIN)/python -m uv pip install --quiet --python $(BIN)/python -e ".[test]"; \
	else \
	  $(BIN)/python -m pip install --quiet --upgrade pip && $(BIN)/python -m pip install --quiet -e ".[test]"; \
	fi
	touch $@

clean:
	rm -rf build runs
