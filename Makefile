# arclight -- top-level commands. Start with `make demo` and `make test` (see README.md).
#
#   make setup     Debian toolchain + .venv with the host package (idempotent, quick when done)
#   make test      the whole suite: lint, native firmware tests, host tests, simulated-board tests
#   make firmware  Uno and Nano images with a flash/RAM report
#   make demo      the end-to-end loopback, run for real
#   make bench     benchmarks -> bench/results/*.json
#   make vectors   regenerate protocol/vectors from the host reference (then review the diff)

SHELL   := /bin/bash
ROOT    := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
VENV    := $(ROOT)/.venv
PY      := $(VENV)/bin/python
STAMPS  := $(ROOT)/build/stamps
PYTHON3 ?= python3
BENCH_SAMPLES ?= 10000
# pytest workers for `make test` (pytest-xdist, one test file a worker at a time); TEST_JOBS=1 runs them in one.
TEST_JOBS ?= $(shell nproc 2>/dev/null || echo 2)

# Debian packages the project needs (toolchain, simulator, flasher, native test deps).
APT_PACKAGES := gcc-avr avr-libc binutils-avr arduino-core-avr simavr libsimavr-dev libsimavrparts1 \
                avrdude nlohmann-json3-dev gcc g++ make python3 python3-venv

.PHONY: setup apt venv test lint firmware native sim demo bench vectors clean

setup: apt venv

apt: $(STAMPS)/apt
$(STAMPS)/apt: $(ROOT)/Makefile
	@mkdir -p $(STAMPS)
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "setup: installing Debian packages: $$missing"; \
	  if [ "$$(id -u)" != 0 ]; then echo "setup: run as root (apt-get) or install: $$missing" >&2; exit 1; fi; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi
	@touch $@

venv: $(STAMPS)/venv
$(STAMPS)/venv: $(ROOT)/host/pyproject.toml $(ROOT)/tests/support/pyproject.toml
	@mkdir -p $(STAMPS)
	@test -x $(PY) || $(PYTHON3) -m venv $(VENV)
	@$(PY) -m pip install -q --upgrade pip >/dev/null
	@$(PY) -m pip install -q -e "$(ROOT)/host[test]" -e "$(ROOT)/tests/support"  # the package + test support
	@touch $@

firmware: apt
	@$(MAKE) --no-print-directory -C firmware all

native: apt
	@$(MAKE) --no-print-directory -C firmware native

sim: apt
	@$(MAKE) --no-print-directory -C firmware sim

lint: venv
	@$(VENV)/bin/ruff check host tests bench hardware

test: setup
	@$(MAKE) --no-print-directory -C firmware all native sim
	@$(VENV)/bin/ruff check host tests bench hardware
	@$(VENV)/bin/pytest -q -n $(TEST_JOBS) --dist loadfile

demo: setup
	@$(MAKE) --no-print-directory -C firmware all native sim >/dev/null
	@$(VENV)/bin/arclight demo

bench: setup
	@$(MAKE) --no-print-directory -C firmware all native sim >/dev/null
	@mkdir -p bench/results
	@$(PY) bench/run.py --samples $(BENCH_SAMPLES)

vectors: venv
	@$(VENV)/bin/arclight vectors --write
	@git -C $(ROOT) diff --stat -- protocol/vectors || true

clean:
	@$(MAKE) --no-print-directory -C firmware clean
	@rm -rf $(ROOT)/build
