# Two commands on a fresh machine: `make demo` and `make test`.
# Each creates .venv if missing and installs the package (editable) with its extras.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
OUT ?= out

.PHONY: demo test test-slow bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,dist]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/rover-dyn demo --out $(OUT)

test: $(STAMP)
	$(PY) -m pytest -q

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

bench: $(STAMP)
	$(VENV)/bin/rover-dyn bench all --out $(OUT)/bench

clean:
	rm -rf $(OUT) .pytest_cache
	find rover_dyn -name '*.nbi' -delete -o -name '*.nbc' -delete
