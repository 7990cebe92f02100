#!/usr/bin/env bash
# `make test` (tools/test.sh) and `make check` (tools/test.sh check).
#
# Both start with ruff (its rules: pyproject.toml's [tool.ruff]), which takes about a second.
#
# `make check`, the edit-test loop: the package's and the exercises' tests and the docstrings'
# examples, without the book (no build, no notebooks, no browser, no PDF) and without the tests
# marked slow (a Jupyter kernel per workbook), in two pytest processes, one per core.
#
# `make test` on two cores (the machine it is written for has two), in two lanes, one per core,
# each starting with one half of nbval over notebooks/ (the generated notebooks split in two
# halves of about equal size): every page executed, cell by cell, in Jupyter's own way, and
# what each notebook's run produced kept (tools/nbval_executed.py). The lane whose half ends
# first goes on with
#   the package's and the exercises' tests, slow ones included, and the docstrings' examples;
# the other, once both halves have ended, with
#   the strict HTML build of the book, which takes the pages' outputs from nbval
#   (tools/execute_pages.py --executed: a page whose notebook failed there is executed again
#   here, and its error reported by the build); the single-page build; then Chromium's print of
#   the PDF beside the tests that read the built book (browser, PDF, the table of contents),
#   the PDF's tests waiting for the print.
# So neither core waits for the other when its half of nbval ends, and every page is executed once, by
# nbval, and the book shows what that run printed: the build checks the same sources (a test
# fails when notebooks/ drifts from book/). Exit status: ruff's, then the first failure of
# nbval, the build's lane, the package's tests, in that order; pytest's 5 ("collected no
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

NBVAL=(-p nbval_executed --nbval-save-executed "$EXECUTED" --nbval-lax --nbval-current-env)

# One lane: nbval over the half given, then the package's tests if the other half is still
# running, else (both halves done) the book's build and the tests of the built book.
lane() {
    local name=$1 rc=0; shift
    PYTHONPATH=tools run_pytest "${NBVAL[@]}" "$@" > "$LOGS/nbval-$name.log" 2>&1 || rc=$?
    say "nbval over half $name ended (exit $rc)"
    echo "$rc" > "$LOGS/nbval-$name.status"
    # Each lane writes its status before it tries the directory, so the lane that fails to
    # make it knows that both halves have ended.
    if mkdir "$LOGS/first-half-done" 2>/dev/null; then
        echo run > "$LOGS/lane-$name.kind"
        lane_run > "$LOGS/lane-$name.log" 2>&1
    else
        echo build > "$LOGS/lane-$name.kind"
        lane_build > "$LOGS/lane-$name.log" 2>&1
    fi
}

print_pdf() {  # Chromium's print of the single page; its status is what the PDF tests wait for
    local prc=0
    mkdir -p _build/pdf
    "$BIN/python" tools/print_pdf.py > _build/pdf/print.log 2>&1 || prc=$?
    echo "$prc" > _build/pdf/print.status
    say "the PDF printed (exit $prc)"
    return "$prc"
}

lane_build() {
    local rc=0 prc=0 pdf_pid
    "$BIN/python" tools/execute_pages.py --executed "$EXECUTED" || rc=$?
    "$BIN/jupyter-book" build . --builder html "${STRICT[@]}" || rc=$?
    say "the strict HTML build ended (exit $rc)"
    if [ "$rc" -eq 0 ]; then "$BIN/jupyter-book" build . --builder singlehtml "${STRICT[@]}" || rc=$?; fi
    [ "$rc" -eq 0 ] || return "$rc"
    echo "The book is at $PWD/_build/html/index.html"
    print_pdf &                   # beside the tests of the built book, which wait for it where they must
    pdf_pid=$!
    MAGCAL_PDF_WAIT=1 run_pytest "${BUILD_TESTS[@]}" || rc=$?
    say "the tests of the built book ended (exit $rc)"
    wait "$pdf_pid" || prc=$?
    cat _build/pdf/print.log
    [ "$prc" -eq 0 ] || rc=$prc
    return "$rc"
}

lane_run() {
    local rc=0 ignore=()
    for t in "${BUILD_TESTS[@]}"; do ignore+=("--ignore=$t"); done
    run_pytest tests "${ignore[@]}" "${DOCTESTS[@]}" || rc=$?
    say "the package's and the exercises' tests ended (exit $rc)"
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

say "two lanes started, each with half of nbval over the notebooks; their output follows when both end"
rm -rf _build
nbval_halves
lane 1 "${HALF1[@]}" &
pid1=$!
lane 2 "${HALF2[@]}" &
pid2=$!
trap 'pkill -P $pid1; pkill -P $pid2; kill $pid1 $pid2 2>/dev/null; rm -rf "$LOGS"; exit 130' INT TERM
rc1=0; wait "$pid1" || rc1=$?
rc2=0; wait "$pid2" || rc2=$?
nbval_rc=0; build_rc=0; run_rc=0
for n in 1 2; do   # a lane killed before it wrote its status counts as failed
    [ -s "$LOGS/nbval-$n.status" ] || echo 1 > "$LOGS/nbval-$n.status"
    names="${HALF1[*]}"; [ "$n" -eq 2 ] && names="${HALF2[*]}"
    echo "=== nbval over half $n: $names (exit $(cat "$LOGS/nbval-$n.status"))"
    cat "$LOGS/nbval-$n.log" 2>/dev/null
    [ "$nbval_rc" -ne 0 ] || nbval_rc=$(cat "$LOGS/nbval-$n.status")
done
for n in 1 2; do
    rc=$rc1; [ "$n" -eq 2 ] && rc=$rc2
    [ -s "$LOGS/lane-$n.kind" ] || { echo "=== lane $n ended before its second part (exit $rc)"; [ "$rc" -ne 0 ] || rc=1; run_rc=$rc; continue; }
    if [ "$(cat "$LOGS/lane-$n.kind")" = build ]; then
        echo "=== the book's build, the PDF and the tests of the built book (exit $rc)"; build_rc=$rc
    else
        echo "=== the package and the exercises (exit $rc)"; run_rc=$rc
    fi
    cat "$LOGS/lane-$n.log"
done
echo "make test: $((SECONDS - start)) s"
[ "$nbval_rc" -eq 0 ] || exit "$nbval_rc"
[ "$build_rc" -eq 0 ] || exit "$build_rc"
exit "$run_rc"
