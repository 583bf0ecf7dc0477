# Two commands on a fresh machine: `make demo` and `make test`; both set up first.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
JIT := $(VENV)/.compiled
# open3d needs libusb at import; mitsuba's LLVM variant needs LLVM 19.
DEBS := libusb-1.0-0 libllvm19

.PHONY: setup debs demo test lint bench realism mutate

setup: debs $(STAMP) $(JIT)

debs:
	@missing=$$(for p in $(DEBS); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || echo $$p; \
	done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:" $$missing; \
	  sudo=$$([ "$$(id -u)" -eq 0 ] || echo sudo); \
	  $$sudo apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$sudo apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml simulator/pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]' -e './simulator[testing,ray]'
	touch $@

# numba kernels compiled once into their cache (texrel/warmup.py,
# sim/warmup.py), again after any source change: not in every process that
# first calls them.
$(JIT): $(STAMP) $(wildcard texrel/*.py sim/*.py sim/*/*.py)
	$(PY) -m sim.warmup
	touch $@

# The main job on the default cell: check it, generate 20 objects x 9 samples
# and 5 tables, train, evaluate, pose, run the paper's experiments (--quick)
# and write out/demo/report.md.
demo: setup
	$(VENV)/bin/texrel check-cell --cell scenes/workcell.toml
	$(VENV)/bin/texrel demo --out out/demo

# pytest exits 5 when it collects nothing: a pass only while no test file exists.
test: setup
	@$(PY) -m pytest; rc=$$?; \
	if [ $$rc -eq 5 ] && [ -z "$$(find tests -name 'test_*.py' -print -quit)" ]; then \
	  echo "no tests yet"; exit 0; fi; exit $$rc

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# Mutation testing of the numeric core ([tool.mutmut] in pyproject.toml): each
# mutant runs the unit tests that reach it, in processes forked from one
# warm pytest; numba's workqueue layer on one thread is fork-safe (OpenMP is
# not). Prints the share of mutants the tests kill; survivors: `mutmut results`.
mutate: setup
	rm -rf mutants
	NUMBA_THREADING_LAYER=workqueue NUMBA_NUM_THREADS=1 $(VENV)/bin/mutmut run --max-children 2
	$(VENV)/bin/mutmut export-cicd-stats
	@$(PY) -c "import json; s = json.load(open('mutants/mutmut-cicd-stats.json')); \
	  n = s['total'] - s['skipped']; k = s['killed'] + s['timeout']; \
	  print(f'mutants killed: {k} of {n} ({100 * k / n:.1f} %);', s)"

bench: setup
	@for f in benchmarks/*.py; do [ "$$f" = benchmarks/common.py ] && continue; \
	  echo "== $$f"; $(PY) $$f || exit 1; done

# What each sensor effect costs: one pair of datasets (objects, tables) per
# effect switched off, plus every effect on, from the same seeds; then
# `texrel experiment realism`. REALISM_SET sets the size of each variant.
REALISM ?= out/realism
REALISM_WORKERS ?= 2
REALISM_SET ?= --object-ids 1-20 --samples 9
REALISM_TABLES ?= --object-ids 1-20 --tables 6 --per-table 3-5
REALISM_OFF ?= calibration_error structured_light ir_dropout exposure_limit bayer lens
realism: setup
	@set -e; for v in all $(REALISM_OFF); do \
	  if [ $$v = all ]; then off=""; dir=all; else off="--off $$v"; dir=no_$$v; fi; \
	  $(VENV)/bin/texrel generate --cell scenes/workcell.toml --object-set scenes/objects100.toml \
	    $(REALISM_SET) --seed 0 --workers $(REALISM_WORKERS) $$off --out $(REALISM)/data/$$dir/objects; \
	  $(VENV)/bin/texrel generate-tables --cell scenes/workcell.toml \
	    --object-set scenes/objects100.toml $(REALISM_TABLES) --seed 0 --workers $(REALISM_WORKERS) $$off \
	    --out $(REALISM)/data/$$dir/tables; \
	done
	$(VENV)/bin/texrel experiment realism --data $(REALISM)/data --out $(REALISM)/report --jobs 2
