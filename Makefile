# mjtestbed: `make demo` (install + main job) and `make test` (install + tests) from a clean clone.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= disable

.PHONY: install lint format test pytest cpp demo clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,ray]'
	# opendis 1.0 (the DIS codec) pins numpy<2 in its metadata, which would push numpy back to 1.x
	# and break rerun-sdk's pyarrow; the code runs on numpy 2 (tests/transport prove it).
	$(BIN)/python -m pip install --quiet --no-deps 'opendis==1.0'
	touch $(STAMP)

install: $(STAMP)

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: install
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

pytest: install
	$(BIN)/pytest

# Engine-free C++ core of the Unreal plugin: CMake build (no third-party packages) and ctest.
CORE_BUILD := unreal_plugin/core/build
cpp:
	cmake -S unreal_plugin/core -B $(CORE_BUILD)
	cmake --build $(CORE_BUILD) -j2
	ctest --test-dir $(CORE_BUILD) --output-on-failure

test: lint cpp pytest

demo: install
	mkdir -p out
	$(BIN)/mjtestbed terrain analyze --preset high_relief --seed 7 --json --out out/terrain
	set -o pipefail; $(BIN)/mjtestbed episode run --seed 3 --record out/episode.rrd --json | tee out/episode.json
	@echo "replay the episode: $(BIN)/mjtestbed replay out/episode.rrd"

clean:
	rm -rf $(VENV) out build *.egg-info
