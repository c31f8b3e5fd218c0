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

# The powdered drink in closed loop: the simulated person's gaze, the loop's bundled recogniser
# (models/recogniser_loop) and the executor at its own threshold (0.5), for 90 simulated
# seconds: the arm takes the pitcher's lid off and sets it down, reaches the spoon, stirs and
# scoops in the pitcher (README.md says what a run at a given commit did; docs/results/loop/).
demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/gaze-autonomy simulate --scenario powdered_drink --confirm \
		--record out/demo.html --out out/demo.json

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check gaze_autonomy tests

bench: $(STAMP)
	mkdir -p out
	$(VENV)/bin/gaze-autonomy bench --out out/bench.json

clean:
	rm -rf $(VENV) out build *.egg-info
