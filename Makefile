# `make demo` and `make test` both create .venv when it is missing and install everything.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint install clean

$(STAMP): pyproject.toml
	@# Open3D's wheel links against the system libusb-1.0; install it when missing (Debian, as root).
	@ldconfig -p | grep -q libusb-1.0 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; \
	  else echo "note: Open3D needs the system library libusb-1.0 (Debian: apt-get install libusb-1.0-0)"; fi; }
	@# tests/test_report_browser.py opens the sweep report in headless Chromium (skipped without it).
	@command -v chromium >/dev/null || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	  else echo "note: the browser test needs chromium (Debian: apt-get install chromium); it is skipped without"; fi; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/graspdemo run --scenario default --out out/demo --rerun

lint: $(STAMP)
	$(BIN)/ruff check graspdemo app detectors pipelines tests
	$(BIN)/lint-imports

test: $(STAMP) lint
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build *.egg-info
