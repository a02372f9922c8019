#!/usr/bin/env bash
# Runs the fuzz harness (src/fuzz.rs) with CASES generated inputs per parser (default
# 10^6) and prints, per parser, the cases, the time, the rate, the failures and the peak
# allocation of one case, then the total. Each parser runs as its own test process (an
# abort in one, such as a refused huge allocation, does not stop the others). Failing
# inputs are saved under target/fuzz-failures/. Exit status: non-zero if any failed.
#
# Usage: scripts/fuzz.sh [CASES] [PARSER...]   (PARSER: a test name, e.g. mcap igc)
# Environment: UPDRAFT_FUZZ_SEED (default 1), FUZZ_JOBS parsers in parallel (default 2).
set -euo pipefail
cases=${1:-1000000}
shift || true
cd "$(dirname "$0")/.."
[[ $cases =~ ^[0-9]+$ ]] || { echo "fuzz: CASES must be a whole number, got '$cases'" >&2; exit 2; }
parsers=("$@")
if [[ ${#parsers[@]} -eq 0 ]]; then
    parsers=(mcap igc runs_csv mavlink_frames scenario_toml allen_csv campaign_merge
        scenario_override reference_csv mavlink_bridge)
fi
# Built once, before the parallel runs.
cargo test --release --bin updraft --no-run 2>&1 | tail -n 1
dir=$(mktemp -d /tmp/updraft-fuzz.XXXXXX)
start=$(date +%s)
echo "fuzz: $cases cases per parser, seed ${UPDRAFT_FUZZ_SEED:-1}, ${FUZZ_JOBS:-2} in parallel (logs: $dir)"
one() {
    # `--exact`: the one test of this parser (mcap, not also mcap_seeds_hold_the_run).
    if UPDRAFT_FUZZ_CASES=$cases nice -n 10 cargo test -q --release --bin updraft "fuzz::$1" \
        -- --exact --nocapture --test-threads=1 >"$dir/$1.log" 2>&1; then
        grep -E '^fuzz [a-z-]+: [0-9]+ cases' "$dir/$1.log"
    else
        grep -E '^fuzz [a-z-]+: [0-9]+ cases|^case [0-9]+|^fuzz: an allocation' "$dir/$1.log" ||
            echo "fuzz $1: FAILED (see $dir/$1.log)"
        return 1
    fi
}
export -f one
export cases dir
set +e
printf '%s\n' "${parsers[@]}" | sed 's/-/_/g' | xargs -P "${FUZZ_JOBS:-2}" -I{} bash -c 'one {}'
status=$?
set -e
echo "fuzz: $(( $(date +%s) - start )) s wall in all; $([[ $status -eq 0 ]] && echo 'no failures' || echo 'FAILURES above')"
exit $status
