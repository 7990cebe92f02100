#!/usr/bin/env bash
# `make test` (tools/test.sh) and `make check` (tools/test.sh check).
#
# Both start with ruff (its rules: pyproject.toml's [tool.ruff]), which takes about a second.
#
# `make check`, the edit-test loop: the package's and the exercises' tests and the docstrings'
# examples, without the book (no build, no notebooks, no browser, no PDF) and without the tests
# marked slow (a Jupyter kernel per workbook), in two pytest processes, one per core.
#
# `make test` on two cores (the machine it is written for has two), in two phases:
#
#   1. nbval over notebooks/, the generated notebooks split in two halves, one per core: every
#      page executed, cell by cell, in Jupyter's own way. tools/nbval_executed.py keeps what each
#      notebook's run produced.
#   2. two lanes, one per core:
#      lane 1: the strict HTML build of the book, which takes the pages' outputs from phase 1
#              (tools/execute_pages.py --executed: a page whose notebook failed there is executed
#              again here, and its error reported by the build); the single-page build; then
#              Chromium's print of the PDF beside the tests that read the built book (browser,
#              PDF, the table of contents), the PDF's tests waiting for the print;
#      lane 2: the package's and the exercises' tests, slow ones included, and the docstrings'
#              examples.
#
# So every page is executed once, by nbval, and the book shows what that run printed: the build
# checks the same sources (a test fails when notebooks/ drifts from book/). Exit status: ruff's,
# then the first failure of phase 1, lane 1, lane 2, in that order; pytest's 5 ("collected no
# tests") counts as a failure.
set -u -o pipefail
cd "$(dirname "$0")/.."

MODE=${1:-test}
BIN=.venv/bin
STRICT=(-W -n --keep-going)
start=$SECONDS
LOGS=$(mktemp -d)
trap 'rm -rf "$LOGS"' EXIT
BUILD_TESTS=(tests/test_browser.py tests/test_pdf.py tests/test_project.py)
EXECUTED=_build/nbval-executed
DOCTESTS=(--doctest-modules magcal_lite)

exec 3>&1                      # the terminal: each lane's steps are announced there as they end
say() { echo "make $MODE [$((SECONDS - start)) s] $*" >&3; }

run_pytest() {  # pytest with 5 ("no tests") turned into 1
    local rc=0
    "$BIN/pytest" -p no:cacheprovider "$@" || rc=$?
    if [ "$rc" -eq 5 ]; then echo "make test: pytest collected no tests in $*; that is a failure here"; rc=1; fi
    return "$rc"
}

nbval_halves() {  # the notebooks in two halves of about equal size, largest first, alternately
    local i=0 files
    mapfile -t files < <(ls -S notebooks/*.ipynb)
    HALF1=(); HALF2=()
    for f in "${files[@]}"; do
        if (( i % 4 == 0 || i % 4 == 3 )); then HALF1+=("$f"); else HALF2+=("$f"); fi
        i=$((i + 1))
    done
}

# Two pytest runs side by side, one per core, with the arguments in the arrays PAIR1 and PAIR2;
# $1 and $2 name them above their output. Exit status: the first run's failure, or the second's.
pytest_pair() {
    local rc1=0 rc2=0 pid
    run_pytest "${PAIR1[@]}" > "$LOGS/pair1.log" 2>&1 &
    pid=$!
    run_pytest "${PAIR2[@]}" > "$LOGS/pair2.log" 2>&1 || rc2=$?
    wait "$pid" || rc1=$?
    echo "=== $1 (exit $rc1)"; cat "$LOGS/pair1.log"
    echo "=== $2 (exit $rc2)"; cat "$LOGS/pair2.log"
    [ "$rc1" -eq 0 ] || return "$rc1"
    return "$rc2"
}

phase_nbval() {
    local rc=0 nbval=(-p nbval_executed --nbval-save-executed "$EXECUTED" --nbval-lax --nbval-current-env)
    nbval_halves
    PAIR1=("${nbval[@]}" "${HALF1[@]}"); PAIR2=("${nbval[@]}" "${HALF2[@]}")
    PYTHONPATH=tools pytest_pair "phase 1: nbval over ${HALF1[*]}" "phase 1: nbval over ${HALF2[*]}" || rc=$?
    say "phase 1: nbval ended (exit $rc)"
    return "$rc"
}

print_pdf() {  # Chromium's print of the single page; its status is what the PDF tests wait for
    local prc=0
    mkdir -p _build/pdf
    "$BIN/python" tools/print_pdf.py > _build/pdf/print.log 2>&1 || prc=$?
    echo "$prc" > _build/pdf/print.status
    say "lane 1: the PDF printed (exit $prc)"
    return "$prc"
}

lane_build() {
    local rc=0 prc=0 pdf_pid
    "$BIN/python" tools/execute_pages.py --executed "$EXECUTED" || rc=$?
    "$BIN/jupyter-book" build . --builder html "${STRICT[@]}" || rc=$?
    say "lane 1: the strict HTML build ended (exit $rc)"
    if [ "$rc" -eq 0 ]; then "$BIN/jupyter-book" build . --builder singlehtml "${STRICT[@]}" || rc=$?; fi
    [ "$rc" -eq 0 ] || return "$rc"
    echo "The book is at $PWD/_build/html/index.html"
    print_pdf &                   # beside the tests of the built book, which wait for it where they must
    pdf_pid=$!
    MAGCAL_PDF_WAIT=1 run_pytest "${BUILD_TESTS[@]}" || rc=$?
    say "lane 1: the tests of the built book ended (exit $rc)"
    wait "$pdf_pid" || prc=$?
    cat _build/pdf/print.log
    [ "$prc" -eq 0 ] || rc=$prc
    return "$rc"
}

lane_run() {
    local rc=0 ignore=()
    for t in "${BUILD_TESTS[@]}"; do ignore+=("--ignore=$t"); done
    run_pytest tests "${ignore[@]}" "${DOCTESTS[@]}" || rc=$?
    say "lane 2: the package's and the exercises' tests ended (exit $rc)"
    return "$rc"
}

say "ruff: $("$BIN/ruff" --version)"
if ! "$BIN/ruff" check .; then
    echo "make $MODE: ruff found the problems above (pyproject.toml's [tool.ruff] has the rules)"
    exit 1
fi

# The test files that need no built book, in two groups of about equal run time (measured: the
# exercises' tests and the compiled kernels' make about half): those, with the doctests, in one,
# everything else in the other.
HEAVY=(tests/test_exercises.py tests/test_kernels.py)
check_lanes() {
    local rest=() rc=0 t skip
    for t in tests/test_*.py; do
        skip=0
        for b in "${BUILD_TESTS[@]}" "${HEAVY[@]}"; do [ "$t" = "$b" ] && skip=1; done
        [ "$skip" -eq 1 ] || rest+=("$t")
    done
    PAIR1=(-q -m "not slow" "${HEAVY[@]}" "${DOCTESTS[@]}"); PAIR2=(-q -m "not slow" "${rest[@]}")
    pytest_pair "the exercises, the compiled kernels and the doctests" "the other tests of the package" || rc=$?
    echo "make check: $((SECONDS - start)) s"
    return "$rc"
}
if [ "$MODE" = check ]; then
    check_lanes
    exit $?
fi

say "phase 1 started: nbval over the notebooks, on both cores"
rm -rf _build
nbval_rc=0; phase_nbval || nbval_rc=$?
say "phase 2 started: two lanes; their full output follows when both end"
lane_build > "$LOGS/build.log" 2>&1 &
build_pid=$!
lane_run > "$LOGS/run.log" 2>&1 &
run_pid=$!
build_rc=0; wait "$build_pid" || build_rc=$?
run_rc=0; wait "$run_pid" || run_rc=$?

echo "=== lane 1: the book's build, the PDF and the tests of the built book (exit $build_rc)"
cat "$LOGS/build.log"
echo "=== lane 2: the package and the exercises (exit $run_rc)"
cat "$LOGS/run.log"
echo "make test: $((SECONDS - start)) s"
[ "$nbval_rc" -eq 0 ] || exit "$nbval_rc"
[ "$build_rc" -eq 0 ] || exit "$build_rc"
exit "$run_rc"
