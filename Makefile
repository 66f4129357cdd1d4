# One command runs the main job, one command passes the tests; both build their own venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/uvms build --out build/fmus
	$(BIN)/uvms demo --out reports/demo

# UVMS_VALGRIND=1: the 10,000 instantiate/free cycles of the FMUs under valgrind run too
test: $(STAMP)
	UVMS_VALGRIND=1 $(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_numpy_reference.py
	$(BIN)/python benchmarks/bench_c_core.py
	$(BIN)/python benchmarks/bench_cosim.py

clean:
	rm -rf $(VENV) reports results build
