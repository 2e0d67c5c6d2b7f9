# pipevision: `make demo` runs the main job, `make test` runs every check.
# Both set up what they need on a fresh machine: the Debian packages libusb-1.0-0
# (open3d cannot import without it) and chromium (the web viewer's browser test), uv (pinned
# with hashes in tools/uv-requirements.txt, in its own venv .uv), and .venv holding exactly
# the versions in uv.lock: the package, its dependencies and the dev tools.
# `make upgrade` is the one step that moves those versions (see README.md, "Set-up").

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
UV_HOME := .uv
UV := $(UV_HOME)/bin/uv
# uv uses this machine's Python (never downloads one) and makes .venv here.
export UV_PYTHON_DOWNLOADS := never
export UV_PROJECT_ENVIRONMENT := $(VENV)

.PHONY: demo test lint typecheck pytest setup system-packages numba-caches bytecode upgrade clean

setup: system-packages $(STAMP)

# Checked on every run (not only when the venv is made): a machine whose venv exists but
# lacks the packages still gets them before the tests.
system-packages:
	@ldconfig -p | grep -q 'libusb-1.0.so.0' || \
		{ echo "installing libusb-1.0-0 (needed by open3d)"; \
		  (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >/dev/null || \
		  { echo "could not install libusb-1.0-0: run 'sudo apt-get install libusb-1.0-0'"; exit 1; }; }
	@command -v chromium >/dev/null || \
		{ echo "installing chromium (the web viewer's browser test)"; \
		  (apt-get update -qq && apt-get install -y -qq chromium) >/dev/null || \
		  { echo "could not install chromium: run 'sudo apt-get install chromium'"; \
		    if [ "$$CI" = true ]; then exit 1; fi; echo "the browser test will be skipped"; }; }

$(UV): tools/uv-requirements.txt
	@test -x $(UV_HOME)/bin/python || $(PYTHON) -m venv $(UV_HOME)
	$(UV_HOME)/bin/pip install -q --disable-pip-version-check --require-hashes \
		-r tools/uv-requirements.txt
	@touch $(UV)

# A changed lock (or pyproject.toml) reinstalls. --locked refuses a lock that is out of date
# with pyproject.toml instead of quietly re-resolving it; the sync removes what the lock lacks.
# --compile-bytecode writes the dependencies' .pyc once: where PYTHONDONTWRITEBYTECODE is set
# every command would otherwise compile ~650 modules from source at start (+1.5-3 s).
$(STAMP): uv.lock pyproject.toml $(UV) | system-packages
	$(UV) sync --locked --extra dev --compile-bytecode --python $(PYTHON)
	@touch $(STAMP)

# numba invalidates a cached kernel only when its own file changes, and kernels call each
# other across files (vision/edges/band_*.py -> band_kernels.py -> kernels.py, rim.py ->
# lens_kernel.py): caches older than the newest file holding a kernel are dropped (compiled
# again on first use). Every such file counts: a pattern of names misses the next new one.
KERNELS := $(shell grep -rl --include='*.py' 'njit.cache=True' pipevision)
numba-caches: bytecode
	@newest=$$(ls -t $(KERNELS) | head -1); find pipevision -name '*.nb[ic]' ! -newer $$newest -delete

# The package's own .pyc (the editable install is not compiled by uv); up to date: ~1 s.
bytecode: $(STAMP)
	@$(BIN)/python -m compileall -q pipevision tools >/dev/null

demo: $(STAMP) numba-caches
	$(BIN)/pipevision demo

lint: $(STAMP)
	$(BIN)/ruff check pipevision tests tools
	$(BIN)/ruff format --check pipevision tests tools

typecheck: $(STAMP)
	$(BIN)/mypy pipevision

pytest: system-packages $(STAMP) numba-caches
	$(BIN)/python -m pytest -q

test: lint typecheck pytest

# The deliberate step that moves versions: uv itself and every locked package to the newest
# release as of now (the cut-off date in pyproject.toml's [tool.uv] exclude-newer), prints
# what moved, installs it, and runs every check. Commit uv.lock, pyproject.toml and
# tools/uv-requirements.txt when it passes.
upgrade: $(UV)
	$(UV_HOME)/bin/python tools/upgrade.py --uv $(UV)
	$(MAKE) test

clean:
	rm -rf $(VENV) $(UV_HOME) .pytest_cache .mypy_cache .ruff_cache
