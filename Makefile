# Every target sets itself up: the virtualenv is created and filled only when missing or
# older than pyproject.toml, the model regenerated only when its manifest is stale.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
ROBOT := modelgen/robots/paper.toml

.PHONY: run test generate bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,plots,mujoco]'
	touch $(STAMP)

generate: $(STAMP)
	$(PY) -m modelgen generate $(ROBOT)

test: generate
	$(PY) -m pytest -q

run: generate
	$(PY) -m coopctl run paper
	$(PY) -m coopctl compare paper_mass_switch

bench: generate
	$(PY) tests/bench.py
	$(PY) tests/bench_mujoco.py

clean:
	rm -rf results build .pytest_cache
	find . -path ./$(VENV) -prune -o -name '*.so' -print -delete
	find . -path ./$(VENV) -prune -o -name __pycache__ -print -exec rm -rf {} +
