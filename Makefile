# The course's two commands: `make book` and `make test`. Each sets itself up (tools/bootstrap.sh;
# `make test` also installs Chromium and the PDF tools where it can: tools/prerequisites.sh).
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

VENV := .venv
BIN := $(VENV)/bin
PY := $(BIN)/python
JB_STRICT := -W -n --keep-going

.PHONY: help venv prerequisites book pdf lab audit notebooks check test bench clean

help:
	@echo "make book       build the HTML book, every page executed, strict (into _build/html)"
	@echo "make check      the edit-test loop: ruff, the package's and the exercises' tests and the doctests,"
	@echo "                without the book (no build, no notebooks, no browser, no PDF); under a minute"
	@echo "make test       everything that checks the project (what CI runs)"
	@echo "make pdf        the book as one PDF (_build/pdf/magcal.pdf), printed by Chromium"
	@echo "make lab        open the exercise workbooks in JupyterLab, from the course's environment"
	@echo "make audit      how the built book fits its column: wide maths, code, phone width, figure text"
	@echo "make notebooks  regenerate notebooks/ and the exercise .ipynb from their MyST sources"
	@echo "make bench      every benchmark: the comparison harness, each chapter's script, a clean book build"
	@echo "                (python benchmarks/run.py --with-tests also times make test; results in benchmarks/)"
	@echo "make clean      remove build outputs"

venv:
	@bash tools/bootstrap.sh

# Chromium, poppler-utils, fontconfig (apt-get, as root) and the pinned axe-core (npm).
prerequisites:
	@bash tools/prerequisites.sh

# A clean _build every time, so that every page is executed. The pages run one kernel per core,
# each kernel reset between its pages (tools/execute_pages.py), into the jupyter-cache the build
# reads their outputs from; the build runs beside them and reads each page once it is stored
# (_ext/await_pages.py).
book: venv
	rm -rf _build
	$(PY) tools/execute_pages.py -- $(BIN)/jupyter-book build . --builder html $(JB_STRICT)
	@echo
	@echo "The book is at $(CURDIR)/_build/html/index.html"
	@echo "Open it with:  python3 -m webbrowser file://$(CURDIR)/_build/html/index.html"

# The single-page build reads the environment that `make book` left in _build/.doctrees: no
# notebook runs again. Chromium prints it (tools/print_pdf.py says why this route).
SINGLEHTML := $(BIN)/jupyter-book build . --builder singlehtml $(JB_STRICT)
pdf: book prerequisites
	$(SINGLEHTML)
	$(PY) tools/print_pdf.py

lab: venv
	$(BIN)/jupyter lab exercises/

audit: venv
	$(PY) tools/layout_audit.py

notebooks: venv
	$(PY) tools/notebooks.py write

# The edit-test loop (tools/test.sh check): ruff, then the tests of the package and the exercises
# and the docstrings' examples, in two lanes, leaving out the book and the tests marked slow.
check: venv
	@bash tools/test.sh check

# What the tests need first (fails at once, saying what to run, where it cannot install it), then
# ruff; then (tools/test.sh) two lanes, one per core, each starting with half of nbval over the
# generated notebooks (keeping each page's outputs). The lane whose half ends first goes on with the
# package's and exercises' tests and the doctests; the other, once both halves have ended, with the
# strict book build (from those outputs), the single-page build, and Chromium's print of the PDF
# beside the tests of the built book (browser, PDF, table of contents).
# pytest's exit code 5 means it collected nothing: that is a failure.
test: prerequisites venv
	@bash tools/test.sh

bench: venv
	$(PY) benchmarks/run.py

clean:
	rm -rf _build .pytest_cache
