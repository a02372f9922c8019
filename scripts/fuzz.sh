#!/usr/bin/env bash
# Runs the fuzz harness (src/fuzz.rs) with CASES generated inputs per parser (default
# 10^6) and prints, per parser, the cases, the time, the rate, the failures and the peak
# allocation of one case, then the total. Failing inputs are saved under
# target/fuzz-failures/. Exit status: non-zero if any parser failed a property.
#
# Usage: scripts/fuzz.sh [CASES] [FILTER]     (FILTER: one parser's test, e.g. mcap)
# Environment: UPDRAFT_FUZZ_SEED (default 1), FUZZ_JOBS parsers in parallel (default 2).
set -euo pipefail
cases=${1:-1000000}
filter=${2:-}
cd "$(dirname "$0")/.."
[[ $cases =~ ^[0-9]+$ ]] || { echo "fuzz: CASES must be a whole number, got '$cases'" >&2; exit 2; }
log=$(mktemp /tmp/updraft-fuzz.XXXXXX)
start=$(date +%s)
echo "fuzz: $cases cases per parser, seed ${UPDRAFT_FUZZ_SEED:-1}, ${FUZZ_JOBS:-2} in parallel (output: $log)"
set +e
UPDRAFT_FUZZ_CASES=$cases nice -n 10 cargo test --release --bin updraft "fuzz::$filter" -- \
    --nocapture --test-threads="${FUZZ_JOBS:-2}" >"$log" 2>&1
status=$?
set -e
grep -E '^fuzz [a-z-]+: [0-9]+ cases' "$log" | sort || true
grep -E '^case [0-9]+|^test .*FAILED|^test result' "$log" || true
echo "fuzz: $(( $(date +%s) - start )) s wall in all; cargo test exited $status"
exit $status
