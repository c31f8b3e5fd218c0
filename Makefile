# `make demo` and `make test` do all the set-up themselves on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: setup demo test lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	# torch first: the CPU build on this machine's disk, so no CUDA build is downloaded.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

# The powdered drink in closed loop: the simulated person's gaze, the bundled recogniser and
# the executor (threshold 0.5: at 0.6 the first reach never fires; see gaze_autonomy/loop/README.md).
# 60 simulated seconds: the arm takes the pitcher's lid off and sets it down, and the recogniser's
# mistakes show (a wrong "manipulate pitcher" closes the lid again first; a wrong "reach pitcher"
# is vetoed). 155 s of wall time measured on the shared two-core machine.
demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/gaze-autonomy simulate --scenario powdered_drink --model models/recogniser \
		--threshold 0.5 --max-time 60 --record out/demo.html --out out/demo.json

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check gaze_autonomy tests

bench: $(STAMP)
	mkdir -p out
	$(VENV)/bin/gaze-autonomy bench --out out/bench.json

clean:
	rm -rf $(VENV) out build *.egg-info
