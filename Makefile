# Two promises: `make demo` and `make test` work on a fresh machine with Python 3.11+ and make.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test install bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	# MAVProxy for the compatibility tests, without its GUI dependencies (vtk, opencv: ~1 GB);
	# its light runtime deps are in the test extra. pyproject cannot say --no-deps.
	$(BIN)/python -m pip install --quiet --no-deps MAVProxy==1.8.75
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/evoguard demo

# Two passes: everything that does not depend on wall-clock timing in parallel on both cores,
# then the real-time end-to-end tests alone, so CPU load cannot change what they judge.
test: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider -n 2 -m "not realtime"
	$(BIN)/python -m pytest -q -p no:cacheprovider -m realtime

bench: $(STAMP)
	$(BIN)/python bench/bench_decision.py

clean:
	rm -rf $(VENV) build *.egg-info
