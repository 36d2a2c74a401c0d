# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup sysdeps demo test test-all bench clean-artifacts

setup: sysdeps $(STAMP)

# open3d's wheel links libusb-1.0 at import time; the report test renders the page in headless Chromium.
APT_PKGS := $(shell ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || echo libusb-1.0-0) \
            $(shell command -v chromium >/dev/null 2>&1 || echo chromium)
sysdeps:
	@if [ -n "$(strip $(APT_PKGS))" ]; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing $(strip $(APT_PKGS)) with apt"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PKGS) >/dev/null; \
	  elif echo "$(APT_PKGS)" | grep -q libusb; then \
	    echo "open3d needs libusb-1.0: run  sudo apt-get update && sudo apt-get install -y $(strip $(APT_PKGS))"; exit 1; \
	  else \
	    echo "note: chromium is missing (the report browser test will be skipped): sudo apt-get install -y chromium"; \
	  fi; \
	fi

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/scf run

test: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest -q

test-all: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m pytest -q -m ''

bench: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m bench

clean-artifacts:
	rm -rf artifacts/*
