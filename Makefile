# One-command entry points. Every target installs what it needs, idempotently:
# Debian packages (only the missing ones), the pinned virtual environment
# (only when the pins change) and the Release build of plugins/ (incremental).
#
#   make run    run the workflow on config.yaml (the embedded synthetic scene)
#   make test   run every test (pytest + ctest)
#   make lint   lint and format checks (snakemake --lint, snakefmt, ruff, clang-format)
#   make build  set up and build the native plugins only
#   make nightly      rebuild every scene and publish the maps (README)
#   make test-slurm   the pipeline on a local one-node SLURM cluster (root)
#   make serve        the localization service on maps/ (MAPS=..., PORT=...; README "Serving maps")
#   make unlock       remove the Snakemake lock a killed run left (README)
#   make test-sanitize  native tests + fuzz corpus under ASan/UBSan (clang)
#   make fuzz         fuzz every native reader FUZZ_SECONDS each (plugins/fuzz)

SHELL := /bin/bash
CORES ?= 2
VENV ?= .venv
PYTHON_BASE ?= python3
BUILD_DIR ?= plugins/build
CONFIG ?= config.yaml
SNAKEMAKE_ARGS ?=

PY := $(VENV)/bin/python
# ccache, when installed, makes rebuilds of other checkouts of the tree cheap.
CCACHE := $(if $(shell command -v ccache),-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
ENVS := workflow/envs
APT_STAMP := $(VENV)/.debian-packages
VENV_STAMP := $(VENV)/.requirements

.PHONY: run test test-python test-native lint format build setup clean help

help:
	@sed -n '1,13p' Makefile

setup: $(VENV_STAMP) build

# Installs only what dpkg does not already report as installed.
$(APT_STAMP): $(ENVS)/debian-packages.txt
	@bash $(ENVS)/install-debian-packages.sh $(ENVS)/debian-packages.txt
	@mkdir -p $(VENV) && touch $@

$(VENV_STAMP): $(APT_STAMP) $(ENVS)/requirements.txt $(ENVS)/constraints.txt
	@test -x $(PY) || $(PYTHON_BASE) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check \
		-r $(ENVS)/requirements.txt -c $(ENVS)/constraints.txt
	@touch $@

# The Python bindings (plugins/python, nanobind from the venv) are part of it.
build: $(APT_STAMP) $(VENV_STAMP)
	@test -f $(BUILD_DIR)/CMakeCache.txt || \
		cmake -S plugins -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=Release $(CCACHE) \
		-DHYBRIDMAP_CORPUS_PYTHON=$(abspath $(PY))
	@grep -q '^HYBRIDMAP_BUILD_PYTHON:BOOL=ON' $(BUILD_DIR)/CMakeCache.txt || \
		cmake -S plugins -B $(BUILD_DIR) -DHYBRIDMAP_BUILD_PYTHON=ON -DPython_EXECUTABLE=$(abspath $(PY))
	cmake --build $(BUILD_DIR) -j $(CORES)

run: setup
	$(VENV)/bin/snakemake --cores $(CORES) --configfile $(CONFIG) \
		--keep-going --printshellcmds $(SNAKEMAKE_ARGS)

test: test-native test-python

test-native: build
	ctest --test-dir $(BUILD_DIR) --output-on-failure -j $(CORES)

test-python: setup
	$(PY) -m pytest tests -ra

# Lint and format checks of every tracked file (CI runs them with `make test`);
# `make format` rewrites the Python and Snakemake files in place.
PY_FILES = $(shell git ls-files '*.py')
SMK_FILES = Snakefile $(shell git ls-files 'workflow/rules/*.smk')
CXX_FILES = $(shell git ls-files 'plugins/*.h' 'plugins/*.cc')

lint: $(VENV_STAMP)
	$(PY) .ci/snakemake_lint.py
	$(VENV)/bin/snakefmt --check $(SMK_FILES)
	$(VENV)/bin/ruff check $(PY_FILES)
	$(VENV)/bin/ruff format --check $(PY_FILES)
	clang-format --dry-run -Werror $(CXX_FILES)

format: $(VENV_STAMP)
	$(VENV)/bin/snakefmt $(SMK_FILES)
	$(VENV)/bin/ruff format $(PY_FILES)

clean:
	rm -rf $(BUILD_DIR) .snakemake results logs benchmarks

# Nightly rebuild of every scene of $(CONFIG), then safe publishing to maps/
# (ops/nightly_rebuild.py; cron and systemd examples in ops/).
# NIGHTLY_ARGS passes more options, e.g. NIGHTLY_ARGS="--scene fountain".
NIGHTLY_ARGS ?=

.PHONY: nightly
nightly: setup
	$(PY) ops/nightly_rebuild.py --configfile $(CONFIG) --cores $(CORES) $(NIGHTLY_ARGS)

# The tiny synthetic pipeline on a one-node SLURM cluster started on this
# machine (installs slurm-wlm and munge; needs root). Not part of `make test`.
.PHONY: test-slurm
test-slurm: setup
	HYBRIDMAP_SLURM=1 $(PY) -m pytest tests/ops/test_slurm_cluster.py -ra -s

# The localization service and web page on the published maps (README
# "Serving maps"): http://127.0.0.1:$(PORT)/
MAPS ?= maps
HOST ?= 127.0.0.1
PORT ?= 8000
SERVE_ARGS ?=

.PHONY: serve
serve: setup
	HYBRIDMAP_PYTHON=$(abspath $(PY)) python/bin/hybridmap serve --maps $(MAPS) --host $(HOST) --port $(PORT) $(SERVE_ARGS)
# After a kill -9, Snakemake's lock stays in .snakemake/locks. Plain
# `snakemake --unlock` fails here ("Workflow requires a total number of
# cores": rules take all cores), so this passes --cores. Working directory:
# SNAKEMAKE_ARGS="-d DIR". Never while a run is alive in that directory.
.PHONY: unlock
unlock:
	@test -x $(PY) || { echo "no $(VENV): run make setup first" >&2; exit 1; }
	$(VENV)/bin/snakemake --unlock --cores 1 --configfile $(CONFIG) $(SNAKEMAKE_ARGS)

# Native tests and the fuzz regression corpus built with clang and
# -fsanitize=address,undefined in $(SANITIZE_DIR) (clang is installed if
# missing); `make fuzz` then fuzzes each reader FUZZ_SECONDS seconds.
SANITIZE_DIR ?= plugins/build-sanitize
FUZZ_SECONDS ?= 60

.PHONY: test-sanitize fuzz sanitize-build
sanitize-build: $(APT_STAMP)
	@bash $(ENVS)/install-debian-packages.sh $(ENVS)/debian-packages-sanitize.txt
	@test -f $(SANITIZE_DIR)/CMakeCache.txt || CC=clang CXX=clang++ cmake -S plugins -B $(SANITIZE_DIR) \
		-DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1" \
		"-DCMAKE_C_FLAGS_RELWITHDEBINFO=-O1 -g1" -DHYBRIDMAP_SANITIZE=ON -DHYBRIDMAP_LIBFUZZER=ON \
		-DHYBRIDMAP_CORPUS_PYTHON=$(abspath $(PY)) $(CCACHE)
	cmake --build $(SANITIZE_DIR) -j $(CORES)

test-sanitize: sanitize-build
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
		ctest --test-dir $(SANITIZE_DIR) --output-on-failure -j $(CORES)

fuzz: sanitize-build
	plugins/fuzz/run_fuzz.sh $(SANITIZE_DIR)/bin $(FUZZ_SECONDS)
