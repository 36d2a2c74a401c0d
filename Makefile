# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := requirements.lock
PIP_VERSION := 26.3.1
PIP_TOOLS_VERSION := 7.6.2

.PHONY: setup sysdeps browser demo loop lint format test test-claims test-all bench lock clean-artifacts

setup: sysdeps $(STAMP)

# open3d's wheel links libusb-1.0 at import time (every command needs it); only the report browser test
# renders the page in headless Chromium, so only `make test` installs the browser.
LIBUSB := $(shell ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || echo libusb-1.0-0)
BROWSER := $(shell command -v chromium >/dev/null 2>&1 || echo chromium)

define apt_install
	@if [ "$$(id -u)" = "0" ]; then \
	  echo "installing $(1) with apt"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(1) >/dev/null; \
	else \
	  echo "$(2): run  sudo apt-get update && sudo apt-get install -y $(1)"; $(3); \
	fi
endef

sysdeps:
ifneq ($(strip $(LIBUSB)),)
	$(call apt_install,$(LIBUSB),open3d needs libusb-1.0,exit 1)
endif

browser:
ifneq ($(strip $(BROWSER)),)
	$(call apt_install,$(BROWSER),note: chromium is missing (the report browser test will be skipped),true)
endif

# The exact versions of requirements.lock (pip, with pip's own index configuration: torch is the CPU build
# 2.13.0+cpu), then the project itself without resolving anything again (setuptools comes from the lock).
# --no-compile: pip would byte-compile all 2 GB of it on one core (over a minute of setup); Python compiles
# and caches each module the first time it is imported instead. That needs bytecode writing on: with
# PYTHONDONTWRITEBYTECODE set (as on these machines) every stage process would compile torch's modules
# again (~5 s a stage), so the recipes run without it (docs/decisions.md #34).
unexport PYTHONDONTWRITEBYTECODE
$(STAMP): pyproject.toml $(LOCK)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q "pip==$(PIP_VERSION)"
	$(BIN)/python -m pip install -q --no-compile -r $(LOCK)
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	@touch $(STAMP)

# Refresh requirements.lock after editing pyproject.toml's dependencies: keeps every existing pin that still
# fits and resolves only what changed; `make lock UPGRADE=1` moves every pin to the newest allowed version.
# Then `make setup` (or `make test`) installs it. pip-tools' resolver, never uv or poetry: on these machines
# they bypass the CPU torch wheel pip finds and pull a multi-GB CUDA build.
lock:
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q "pip==$(PIP_VERSION)" "pip-tools==$(PIP_TOOLS_VERSION)"
	$(BIN)/pip-compile --quiet --strip-extras --allow-unsafe --no-emit-index-url --no-emit-find-links \
	  --extra dev $(if $(UPGRADE),--upgrade) --output-file $(LOCK) pyproject.toml

demo: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/scf run

# the diagnose loop in one command on the current params (the demo world): step 0 recorded (or the last step of
# loop.json resumed), then diagnose's accepted effects and sized remedies switched on, the pipeline rerun and each
# step recorded until diagnose finds nothing new or 4 steps; the table in the terminal, the figure in
# artifacts/loop-run.html, the report's loop panel (docs/closing-the-gap.md "The loop in one command")
loop: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/scf loop run

# the formatter and the linter (pyproject.toml [tool.ruff]); `make format` applies both where they can
lint: setup
	$(BIN)/ruff format --check --quiet .
	$(BIN)/ruff check --quiet .

format: setup
	$(BIN)/ruff format --quiet .
	$(BIN)/ruff check --quiet --fix .

test: setup browser lint
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest -q

# the slow tests that guard the docs' claims (null worlds, a slice of the sweep, the malformed-recording corpus,
# the overfit check); .ci/run runs it after `make test`
test-claims: setup browser
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest -q -m claims

test-all: setup browser
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest -q -m ''

bench: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m bench

clean-artifacts:
	rm -rf artifacts/*
