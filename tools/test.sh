#!/usr/bin/env bash
# `make test` (tools/test.sh) and `make check` (tools/test.sh check).
#
# Both start with ruff (its rules: pyproject.toml's [tool.ruff]), which takes about a second.
#
# `make check`, the edit-test loop: the package's and the exercises' tests and the docstrings'
# examples, without the book (no build, no notebooks, no browser, no PDF) and without the tests
# marked slow (a Jupyter kernel per workbook), in two pytest processes, one per core.
#
# `make test` in two lanes, one per core (the machine it is written for has two):
#
#   lane 1: the strict HTML build of the book (every page executed), the single-page build, then
#           the tests that read the built book (browser, PDF, the table of contents);
#   lane 2: nbval over notebooks/ (every page executed a second time, in Jupyter's own way);
#           once the single page exists, Chromium's print of the PDF, which lane 1's PDF tests
#           wait for; then the package's and the exercises' tests, slow ones included, and the
#           docstrings' examples.
#
# The two executions of the pages share no work (nbval must run each notebook itself to compare
# its outputs), but they need not wait for each other. Exit status: the first lane's failure, or
# the second's; pytest's 5 ("collected no tests") counts as a failure.
set -u -o pipefail
cd "$(dirname "$0")/.."

MODE=${1:-test}
BIN=.venv/bin
STRICT=(-W -n --keep-going)
start=$SECONDS
LOGS=$(mktemp -d)
trap 'rm -rf "$LOGS"' EXIT
BUILD_TESTS=(tests/test_browser.py tests/test_pdf.py tests/test_project.py)
DOCTESTS=(--doctest-modules magcal_lite)
SINGLE_DONE="$LOGS/single.status"

exec 3>&1                      # the terminal: each lane's steps are announced there as they end
say() { echo "make test [$((SECONDS - start)) s] $*" >&3; }

run_pytest() {  # pytest with 5 ("no tests") turned into 1
    local rc=0
    "$BIN/pytest" -p no:cacheprovider "$@" || rc=$?
    if [ "$rc" -eq 5 ]; then echo "make test: pytest collected no tests in $*; that is a failure here"; rc=1; fi
    return "$rc"
}

lane_build() {
    local rc=0
    rm -rf _build
    "$BIN/jupyter-book" build . --builder html "${STRICT[@]}" || rc=$?
    say "lane 1: the strict HTML build ended (exit $rc)"
    if [ "$rc" -eq 0 ]; then "$BIN/jupyter-book" build . --builder singlehtml "${STRICT[@]}" || rc=$?; fi
    echo "$rc" > "$SINGLE_DONE"
    [ "$rc" -eq 0 ] || return "$rc"
    echo "The book is at $PWD/_build/html/index.html"
    MAGCAL_PDF_WAIT=1 run_pytest "${BUILD_TESTS[@]}" || rc=$?
    say "lane 1: the tests of the built book ended (exit $rc)"
    return "$rc"
}

lane_run() {
    local rc=0 ignore=()
    for t in "${BUILD_TESTS[@]}"; do ignore+=("--ignore=$t"); done
    run_pytest notebooks --nbval-lax --nbval-current-env || rc=$?
    say "lane 2: nbval ended (exit $rc)"
    while [ ! -f "$SINGLE_DONE" ]; do sleep 2; done          # the single page, from lane 1
    if [ "$(cat "$SINGLE_DONE")" = 0 ]; then
        mkdir -p _build/pdf
        local prc=0
        "$BIN/python" tools/print_pdf.py > _build/pdf/print.log 2>&1 || prc=$?
        echo "$prc" > _build/pdf/print.status
        cat _build/pdf/print.log
        [ "$prc" -eq 0 ] || rc=$prc
        say "lane 2: the PDF printed (exit $prc)"
    fi
    local trc=0
    run_pytest tests "${ignore[@]}" "${DOCTESTS[@]}" || trc=$?
    say "lane 2: the package's and the exercises' tests ended (exit $trc)"
    [ "$trc" -eq 0 ] || rc=$trc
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
    local rest=() rc1=0 rc2=0 t skip
    for t in tests/test_*.py; do
        skip=0
        for b in "${BUILD_TESTS[@]}" "${HEAVY[@]}"; do [ "$t" = "$b" ] && skip=1; done
        [ "$skip" -eq 1 ] || rest+=("$t")
    done
    run_pytest -q -m "not slow" "${HEAVY[@]}" "${DOCTESTS[@]}" > "$LOGS/check1.log" 2>&1 &
    local pid1=$!
    run_pytest -q -m "not slow" "${rest[@]}" > "$LOGS/check2.log" 2>&1 || rc2=$?
    wait "$pid1" || rc1=$?
    echo "=== the exercises, the compiled kernels and the doctests (exit $rc1)"; cat "$LOGS/check1.log"
    echo "=== the other tests of the package (exit $rc2)"; cat "$LOGS/check2.log"
    echo "make check: $((SECONDS - start)) s"
    [ "$rc1" -eq 0 ] || return "$rc1"
    return "$rc2"
}
if [ "$MODE" = check ]; then
    check_lanes
    exit $?
fi

say "two lanes started; their full output follows when both end"
lane_build > "$LOGS/build.log" 2>&1 &
build_pid=$!
lane_run > "$LOGS/run.log" 2>&1 &
run_pid=$!
build_rc=0; wait "$build_pid" || build_rc=$?
run_rc=0; wait "$run_pid" || run_rc=$?

echo "=== lane 1: the book's build and the tests of the built book (exit $build_rc)"
cat "$LOGS/build.log"
echo "=== lane 2: nbval, the package and the exercises, the PDF (exit $run_rc)"
cat "$LOGS/run.log"
echo "make test: $((SECONDS - start)) s"
[ "$build_rc" -eq 0 ] || exit "$build_rc"
exit "$run_rc"
