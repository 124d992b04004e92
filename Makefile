# mjtestbed: `make demo` (install + main job) and `make test` (install + tests) from a clean clone.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= disable

.PHONY: install deps lint format test pytest cpp docs demo clean

$(STAMP): pyproject.toml
	@echo "installing mjtestbed and its dependencies into $(VENV) (quiet; a few minutes the first time) ..."
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,ray,docs,gpu]'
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

# The suite on PYTEST_WORKERS pytest-xdist workers (0: serial); tests/conftest.py keeps each test
# file on one worker.
PYTEST_WORKERS ?= 2
pytest: install
	$(BIN)/pytest -n $(PYTEST_WORKERS) --durations=25

# Debian packages the tests need, installed when missing (as root, with apt-get): ZeroMQ and
# nlohmann/json for the C++ lockstep SUT client, tshark (Wireshark's DIS dissector judges our
# PDUs), chromium (the browser test of the rerun web viewer, tests/web, drives it with Playwright).
# Missing packages that cannot be installed stop the build with their names.
DEBIAN_PACKAGES := libzmq3-dev nlohmann-json3-dev pkg-config tshark chromium
deps:
	@missing=""; for p in $(DEBIAN_PACKAGES); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ]; then \
	    echo "installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	      apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	  else echo "missing Debian packages:$$missing (apt-get install them as root)"; exit 1; fi; \
	fi

# Engine-free C++ core of the Unreal plugin: CMake build (no third-party packages) and ctest;
# then the C++ reference lockstep SUT client (leaves bridge/clients/cpp/build/sut_client).
CORE_BUILD := unreal_plugin/core/build
SUT_CLIENT_BUILD := bridge/clients/cpp/build
cpp: deps
	cmake -S unreal_plugin/core -B $(CORE_BUILD)
	cmake --build $(CORE_BUILD) -j2
	ctest --test-dir $(CORE_BUILD) --output-on-failure
	cmake -S bridge/clients/cpp -B $(SUT_CLIENT_BUILD)
	cmake --build $(SUT_CLIENT_BUILD) -j2

# The docs site (mkdocs.yml), strict: a broken link, a missing page or a bad docstring fails.
# Its CLI reference, ICD and results pages are generated from the code at build time.
docs: install
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet
	@echo "docs: site/index.html"

test: deps lint cpp docs pytest

demo: install
	mkdir -p out
	$(BIN)/mjtestbed terrain analyze --preset high_relief --seed 7 --out out/terrain
	$(BIN)/mjtestbed episode run --seed 3 --record out/episode.rrd --json-out out/episode.json
	$(BIN)/mjtestbed twin out/episode.rrd --out out/twin --every 100
	@echo "figures: out/terrain/classes.png (the terrain classes), out/twin/frame_*.png (the episode)"
	@echo "machine-readable: out/terrain/summary.json, out/episode.json (mjtestbed ... --json)"

clean:
	rm -rf $(VENV) out site build *.egg-info $(CORE_BUILD) $(SUT_CLIENT_BUILD)
