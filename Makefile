# reconflab: a thin driver over the `reconflab` CLI. Per-run rules are generated from the
# campaign manifests (raw/<campaign>/campaign.toml) into $(RULES) by `reconflab rules`.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VENV_STAMP := $(VENV)/.installed
RECONFLAB := $(VENV)/bin/reconflab
RAW := raw
PROCESSED := processed
REPORTS := reports
RULES := $(PROCESSED)/rules.mk
DEMO_SEED ?= 1

.DEFAULT_GOAL := all
# Parallel by default, one job per core; an explicit -j on the command line wins.
ifeq ($(filter -j%,$(MAKEFLAGS))$(findstring j,$(firstword -$(MAKEFLAGS))),)
MAKEFLAGS += -j$(shell nproc 2>/dev/null || echo 1)
endif
.DELETE_ON_ERROR:
.PHONY: all setup test lint bench browser clean help

# Goals that need no campaign rules (and so never trigger demo generation).
NO_RULES_GOALS := setup test lint bench browser clean help
ifneq ($(filter-out $(NO_RULES_GOALS),$(or $(MAKECMDGOALS),all)),)
-include $(RULES)
endif

MANIFESTS := $(sort $(wildcard $(RAW)/*/campaign.toml) $(RAW)/demo/campaign.toml)
SOURCES := $(wildcard pipeline/*.py pipeline/*/*.py pipeline/*/templates/* model/*.py)

# The paper exports first: the longest job, so that make -j starts it once the summary is there.
all: $(filter %/MANIFEST.json,$(CAMPAIGN_TARGETS)) $(CAMPAIGN_TARGETS) ## install, generate the demo campaign if missing, build every report
	@for f in $(filter %/index.html,$(CAMPAIGN_TARGETS)); do echo "report: $$f"; done

setup: $(VENV_STAMP) ## create .venv and install reconflab with its pinned dependencies

$(VENV_STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[dev]'
	touch $@

$(RAW)/demo/campaign.toml: | $(VENV_STAMP)
	$(RECONFLAB) synth $(RAW)/demo --seed $(DEMO_SEED)

$(RULES): $(MANIFESTS) $(SOURCES) | $(VENV_STAMP)
	$(RECONFLAB) rules $(RAW) --out $@

test: $(VENV_STAMP) browser ## ruff, then the test suite
	$(VENV)/bin/ruff check .
	$(VENV)/bin/python -m pytest

lint: $(VENV_STAMP) ## ruff only
	$(VENV)/bin/ruff check .

browser: ## Debian's chromium for the browser tests (installed when missing and we are root)
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || echo "note: chromium not installed; browser tests will be skipped"; }

bench: $(VENV_STAMP) ## side-by-side speed comparisons (prints ratio tables)
	$(VENV)/bin/python -m pip install --quiet -e '.[bench]'
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(VENV)/bin/python $$b || exit 1; done

clean: ## remove processed/ and reports/ (never raw/)
	rm -rf $(PROCESSED) $(REPORTS)

help:
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'
