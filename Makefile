# Every target sets itself up: the virtualenv is created and filled only when missing or
# older than pyproject.toml, the model regenerated only when its manifest is stale.
# In a checkout, compiled libraries are cached in .cache/ (elsewhere: the user cache).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# the committed models, generated from modelgen/robots/<name>.toml into generated/<name>/
# (largest first, so that two at a time end together)
MODELS := tiago so101_base ur5_base paper tall
export COOPCTL_CACHE := $(CURDIR)/.cache

.PHONY: run test test-slow generate bench study-identified mutation-test docs clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,plots,mujoco,dask,docs,identify]'
	touch $(STAMP)

# two at a time: each is one gcc, and the largest (tiago) takes as long as the rest together
generate: $(STAMP)
	printf 'modelgen/robots/%s.toml\n' $(MODELS) | xargs -n 1 -P 2 $(PY) -m modelgen generate

# the suite on every core (pytest-xdist): 812 tests take ≈ 10 CPU minutes warm, 14 cold
test: generate
	$(PY) -m pytest -q -n auto

# the tests marked slow (kill loops at many instants); `make test` leaves them out
test-slow: generate
	$(PY) -m pytest -q -m slow

run: generate
	$(PY) -m coopctl run paper
	$(PY) -m coopctl compare paper_mass_switch

bench: generate
	$(PY) tests/bench.py

# tiago_pair with the URDF's, the identified and the true nominal model on one truth (≈ 2 min)
study-identified: generate
	$(PY) tests/study_identified_nominal.py

mutation-test: generate
	$(PY) tests/mutation_check.py

# the site of docs/ into site/, the API reference from the docstrings; a warning fails it
docs: $(STAMP)
	$(PY) -m mkdocs build --strict --site-dir site

clean:
	rm -rf results .cache build .pytest_cache site
	find . -path ./$(VENV) -prune -o -name __pycache__ -print -exec rm -rf {} +
