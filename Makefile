# Two commands do all set-up on a fresh machine (Python >= 3.10 with venv):
#   make run    create .venv, install crashval, run the seed comparison (reports/seed/)
#   make test   the same set-up, then ruff, the documentation site and the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test check docs bench clean

# pip's and setuptools' own lines (an editable install's notice) go to $(VENV)/install.log,
# shown whole if the install fails: a first run prints crashval's lines only.
$(BIN)/crashval: pyproject.toml
	@echo "crashval: setting up $(VENV) (about a minute; pip's output in $(VENV)/install.log)"
	@$(PYTHON) -m venv $(VENV)
	@{ $(BIN)/python -m pip install --quiet --upgrade pip && \
	   $(BIN)/python -m pip install --quiet -e '.[test,all]'; } > $(VENV)/install.log 2>&1 \
	   || { cat $(VENV)/install.log; exit 1; }
	@touch $@

run: $(BIN)/crashval
	@$(BIN)/crashval run --preset seed

# ruff first (seconds), then every test, the slow ones too (what CI runs), in parallel
# (pytest-xdist, one worker per core, a module per worker: pyproject's addopts). `make check`
# is the loop while working: ruff and the tests not marked slow (marked so, or measured at a
# second or more in tests/durations.json: pytest --store-durations rewrites it). Regenerate the pinned
# expected values on purpose with $(BIN)/python -m pytest --force-regen, then review the
# diff of tests/expected.json.
test: $(BIN)/crashval
	$(BIN)/ruff check .
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet
	$(BIN)/python -m pytest

# The documentation site into site/ (mkdocs.yml; a broken link or reference fails it).
docs: $(BIN)/crashval
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

check: $(BIN)/crashval
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -m "not slow"

bench: $(BIN)/crashval
	$(BIN)/python benchmarks/bench_engines.py
	$(BIN)/python benchmarks/bench_report.py
	$(BIN)/python benchmarks/bench_converge.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_ratings.py
	$(BIN)/python benchmarks/bench_teach.py

# numba's cache (cache=True) is keyed on each function's own file: after editing a compiled
# helper (reference/integrators/forces.py), the cached callers in other files are stale;
# after a module is renamed or moved, its cache names the old module.
clean:
	rm -rf $(VENV) reports/seed reports/seed-front reports/test-artifacts site build/api-src
	find . -name '*.nbi' -o -name '*.nbc' | xargs rm -f
