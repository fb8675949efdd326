# Two commands set everything up on a fresh machine:
#   make demo   create .venv if needed, install, run the main job on the built-in synthetic task
#   make test   same venv, run the whole test suite
# Both are idempotent: the install step reruns only when pyproject.toml changes.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO_OUT ?= demo-out

.PHONY: demo test install clean bench golden

install: $(STAMP)

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# torch and torchvision come first, pinned, so pip takes them from this machine's disk.
$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet torch==2.14.1 torchvision==0.29.1
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/tscdl run --out $(DEMO_OUT)

test: $(STAMP)
	$(PY) -m pytest

# regenerate tests/golden/*.csv after a change that alters results on purpose (commit them with the change)
golden: $(STAMP)
	TSCDL_REGEN_GOLDEN=1 $(PY) -m pytest tests/test_golden.py -q

BENCH_STAMP := $(VENV)/.bench-installed

$(BENCH_STAMP): pyproject.toml | $(STAMP)
	$(PY) -m pip install --quiet -e ".[dev,bench]"
	$(PY) -m pip install --quiet --no-deps "aeon==1.6.0" "seglearn==1.2.5"
	touch $(BENCH_STAMP)

bench: $(STAMP) $(BENCH_STAMP)
	for f in benchmarks/[a-z]*.py; do $(PY) $$f || exit 1; done

clean:
	rm -rf $(DEMO_OUT) .pytest_cache
