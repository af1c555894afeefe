# Two commands do all the set-up: `make demo` and `make test` create .venv, build the C++ core
# and install sheris (editable) when needed. Python edits are live; C++ edits rebuild here.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.sheris-installed
BUILD_DEPS := 'scikit-build-core>=0.10' 'nanobind>=2.4' 'cmeel-eigen>=3.4'
SOURCES := pyproject.toml CMakeLists.txt $(shell find cpp -name '*.cpp' -o -name '*.hpp')

.PHONY: demo tour test test-fast install bench clean

demo: $(STAMP)
	mkdir -p out && $(VENV)/bin/sheris evaluate --save-runs out/runs -o out/evaluation.html

tour: $(STAMP)
	$(VENV)/bin/sheris tour

# The timing-sensitive tests alone, then the rest on two workers (tests/conftest.py: SERIAL).
test: $(STAMP)
	$(PY) -m pytest -q -m serial; a=$$?; $(PY) -m pytest -q -n 2 -m "not serial"; exit $$((a | $$?))

# The quick subset while you work (under 2 minutes on 2 cores): every test not marked slow
# (tests/conftest.py marks them); `make test` runs them all.
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "serial and not slow"; a=$$?; \
	  $(PY) -m pytest -q -n 2 -m "not serial and not slow"; exit $$((a | $$?))

install: $(STAMP)

bench: $(STAMP)
	for b in benchmarks/*.py; do $(PY) $$b || exit 1; done

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP): $(PY) $(SOURCES)
	$(PY) -m pip install -q $(BUILD_DEPS)
	$(PY) -m pip install -q --no-build-isolation -e '.[test]'
	touch $(STAMP)

clean:
	rm -rf $(VENV) build
