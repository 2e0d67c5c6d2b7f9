# pipevision: `make demo` runs the main job, `make test` runs every check.
# Both set up what they need on a fresh machine: the Debian packages libusb-1.0-0
# (open3d cannot import without it) and chromium (the web viewer's browser test), a .venv,
# and the package with its dev extras.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck pytest setup system-packages numba-caches clean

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

$(STAMP): pyproject.toml | system-packages
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[dev]'
	@touch $(STAMP)

# numba invalidates a cached kernel only when its own file changes, and the edge kernels
# call each other across files (vision/edges/band_*.py -> band_kernels.py -> kernels.py):
# caches older than the newest of those files are dropped (compiled again on first use).
KERNELS := $(wildcard pipevision/vision/edges/kernels.py pipevision/vision/edges/band_*.py)
numba-caches:
	@newest=$$(ls -t $(KERNELS) | head -1); find pipevision -name '*.nb[ic]' ! -newer $$newest -delete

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

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
