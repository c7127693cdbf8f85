# stripescan: `make run` starts the workstation, `make test` runs the whole suite.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint typecheck pytest chromium genicam postgresql train bench docs clean \
	test-browser-loaded

$(STAMP): pyproject.toml | genicam
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first, pinned: this version installs from the CPU-only wheel on disk.
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev,train,study,plots]'
	$(BIN)/pip install -q -e '.[genicam]' \
	  || echo "PyGObject did not build (no Aravis or girepository): the GenICam tests will skip"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/stripescan serve

chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the browser tests"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) \
	  || (sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium); }

# Aravis and what PyGObject builds against (the GenICam camera and its tests' fake camera).
GENICAM_DEBS := aravis-tools gir1.2-aravis-0.8 libgirepository1.0-dev libcairo2-dev pkg-config

genicam:
	@dpkg -s $(GENICAM_DEBS) >/dev/null 2>&1 || { \
	  echo "installing Debian's Aravis for the GenICam camera and its tests"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(GENICAM_DEBS)) \
	  || (sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(GENICAM_DEBS)) \
	  || echo "could not install $(GENICAM_DEBS): the GenICam tests will skip"; }

# The store's tests run on a real PostgreSQL server too, started by them (tests/pg.py).
postgresql:
	@ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || { \
	  echo "installing Debian's postgresql for the store's tests"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql) \
	  || (sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql); }

lint: $(STAMP)
	$(BIN)/ruff check backend tests examples docs

typecheck: $(STAMP)
	$(BIN)/mypy backend/stripescan

pytest: $(STAMP) chromium genicam postgresql
	@$(BIN)/python -c "import gi" 2>/dev/null || $(BIN)/pip install -q -e '.[genicam]' \
	  || echo "PyGObject did not build: the GenICam tests will skip"
	STRIPESCAN_CPU_HOGS= $(BIN)/pytest -q

# The suite leaves the checkout as it was: screenshots and artefacts go to test-artifacts/
# (`make docs` writes docs/ui_*.png). `.ci/run` checks it with git status.
test: lint typecheck pytest

# The browser suite three times in a row, each beside one CPU-bound process a core
# (tests/browser/cpuhogs.py); stops at the first failing pass (docs/reliability.md, Load).
test-browser-loaded: $(STAMP) chromium
	@for pass in 1 2 3; do \
	  echo "loaded browser pass $$pass of 3"; \
	  STRIPESCAN_CPU_HOGS=1 $(BIN)/pytest -q -p no:cacheprovider tests/browser || exit 1; \
	done

# docs/ui_*.png, the operator UI's screenshots, regenerated (tests/browser/test_screenshots.py).
docs: $(STAMP) chromium
	STRIPESCAN_DOCS_SCREENSHOTS=1 $(BIN)/pytest -q -p no:cacheprovider tests/browser/test_screenshots.py

train: $(STAMP)
	$(BIN)/stripescan train

bench: $(STAMP)
	$(BIN)/stripescan bench

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
