# gear-twin — install, demo, test.  `make demo` then `make test` on a fresh machine.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
TORCH_PIN ?= torch==2.13.0
DEMO_DIR ?= examples/cabinet_door
DEMO_OUT ?= out/demo
export MUJOCO_GL ?= egl

.PHONY: install test test-slow demo clean sysdeps

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

sysdeps:
	@# open3d needs libusb-1.0 at import time; install the Debian package only when missing
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
		echo "installing libusb-1.0-0 (needed by open3d)"; \
		(apt-get update -qq && apt-get install -y -qq libusb-1.0-0) || \
		(sudo apt-get update -qq && sudo apt-get install -y -qq libusb-1.0-0); \
	fi

$(VENV)/.installed: pyproject.toml $(BIN)/python
	$(MAKE) sysdeps
	@# torch first: a bare torch requirement would pull a multi-GB CUDA build
	$(BIN)/pip install -q "$(TORCH_PIN)"
	@# batch: Ray, for gear-twin batch --ray (its tests run in the default suite)
	$(BIN)/pip install -q -e ".[dev,batch,envs]"
	touch $@

install: $(VENV)/.installed

test: install
	MUJOCO_GL=egl $(BIN)/python -m pytest -q

test-slow: install
	MUJOCO_GL=egl $(BIN)/python -m pytest -q -m slow

demo: install
	$(BIN)/gear-twin synth cabinet_door -o $(DEMO_DIR) --overwrite
	$(BIN)/gear-twin build $(DEMO_DIR) -o $(DEMO_OUT)/asset.urdf --preset fast --overwrite
	@echo "report: $(DEMO_OUT)/report.html"

clean:
	rm -rf $(VENV) out .pytest_cache
