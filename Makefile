# Two commands set everything up on a fresh machine:
#   make demo   create .venv if needed, install, compare the three models on the built-in synthetic task and
#               print where report.html is
#   make test   same venv, run the whole test suite (notebooks included); installs Debian's chromium for the
#               browser test where it can (root and apt-get), and goes on without it where it cannot
# Both are idempotent: the install step reruns only when pyproject.toml changes.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO_OUT ?= demo-out

.PHONY: demo test install clean bench golden chromium

install: $(STAMP)

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# torch and torchvision come first, pinned, so pip takes them from this machine's disk.
$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet torch==2.14.1 torchvision==0.29.1
	$(PY) -m pip install --quiet -e ".[dev,sim]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/tscdl compare --out $(DEMO_OUT)

# the browser test (tests/report/test_browser.py) skips with its reason when chromium is absent
chromium:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >/dev/null 2>&1; } || \
	  echo "chromium not installed (needs root and apt-get): the browser test will be skipped"

# two processes, a test file at a time (its module fixtures are built once); files holding a slow test go first
# (tests/conftest.py). PYTEST_ARGS="-n 0" runs it serially.
PYTEST_ARGS ?= -n 2 --dist loadfile --no-loadscope-reorder

test: $(STAMP) chromium
	$(PY) -m pytest $(PYTEST_ARGS)

# regenerate tests/golden/*.csv after a change that alters results on purpose (commit them with the change)
golden: $(STAMP)
	TSCDL_REGEN_GOLDEN=1 $(PY) -m pytest tests/test_golden.py -q

BENCH_STAMP := $(VENV)/.bench-installed

$(BENCH_STAMP): pyproject.toml | $(STAMP)
	$(PY) -m pip install --quiet -e ".[dev,bench]"
	$(PY) -m pip install --quiet --no-deps "aeon==1.6.0" "seglearn==1.2.5"
	touch $(BENCH_STAMP)

# claspy 0.2.8 pins numpy < 2.3, scipy < 1.16 and scikit-learn < 1.8 (and needs numba): it gets an environment of its
# own, which benchmarks/_claspy_peer.py runs in on the same demos as every other method
CLASPY_PY := .venv-claspy/bin/python

$(CLASPY_PY):
	$(PYTHON) -m venv .venv-claspy
	$(CLASPY_PY) -m pip install --quiet "claspy==0.2.8"

bench: $(STAMP) $(BENCH_STAMP) $(CLASPY_PY)
	for f in benchmarks/[a-z]*.py; do $(PY) $$f || exit 1; done

clean:
	rm -rf $(DEMO_OUT) .pytest_cache
