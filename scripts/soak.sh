#!/usr/bin/env bash
# Realtime soak: runs the multi-process bench on the wall clock and samples the resident
# memory (VmRSS from /proc) of the launcher and of every component process, then prints
# per process the RSS at the end of the warm-up, the peak, the end and the fitted slope
# in KiB per hour. Exits non-zero if the run fails or any process grows by more than the
# bound over the sampled window (after the warm-up).
#
# Usage: scripts/soak.sh [DURATION_S]        (default 3600: the 1 h soak)
# Environment:
#   SOAK_INTERVAL_S   seconds between samples (default 10)
#   SOAK_WARMUP_S     samples before this wall time are not in the growth check (default 120;
#                     the allocators, the recorder's first chunks and the launcher's exact
#                     timing samples, 4096 ticks, settle)
#   SOAK_MAX_GROWTH_KIB  the bound: growth of any process from the end of the warm-up to the
#                     end of the run, and its fitted slope scaled to the window, in KiB
#                     (default 2048 = 2 MiB)
#   SOAK_DIR          where the flight log, the samples (rss.csv) and the run's output go
#                     (default: a new directory under /tmp)
#   UPDRAFT_BIN       the updraft binary (default target/release/updraft; it is copied, so
#                     a rebuild during the soak does not change the binary under test)
#   SOAK_ARGS         extra arguments for `updraft run`; default: the default scenario with a
#                     40 km region (in the 4 km one the thermal's drift carries the aircraft
#                     out after 2 812 s, ending the run before the hour), as
#                     "--scenario DIR/soak.toml"
set -euo pipefail

duration=${1:-3600}
interval=${SOAK_INTERVAL_S:-10}
warmup=${SOAK_WARMUP_S:-120}
bound=${SOAK_MAX_GROWTH_KIB:-2048}
repo=$(cd "$(dirname "$0")/.." && pwd)
bin=${UPDRAFT_BIN:-$repo/target/release/updraft}
dir=${SOAK_DIR:-$(mktemp -d /tmp/updraft-soak.XXXXXX)}
mkdir -p "$dir"

for v in "$duration" "$interval" "$warmup" "$bound"; do
    [[ $v =~ ^[0-9]+$ ]] || { echo "soak: not a whole number: '$v'" >&2; exit 2; }
done
[[ -x $bin ]] || { echo "soak: no updraft binary at $bin (cargo build --release)" >&2; exit 2; }
cp "$bin" "$dir/updraft"

if [[ -z ${SOAK_ARGS:-} ]]; then
    "$dir/updraft" scenario default |
        sed 's/^region_size_m = 4000.0$/region_size_m = 40000.0/; s/^name = "paper-default"$/name = "soak"/' \
            >"$dir/soak.toml"
    grep -q '^region_size_m = 40000.0$' "$dir/soak.toml" ||
        { echo "soak: could not widen the default scenario's region" >&2; exit 2; }
    SOAK_ARGS="--scenario $dir/soak.toml"
fi

samples=$dir/rss.csv
echo "t_s,pid,process,phase,rss_kib" >"$samples"
echo "soak: $duration s realtime run, RSS every $interval s, warm-up $warmup s, bound $bound KiB; files in $dir"

# shellcheck disable=SC2086
nice -n 5 "$dir/updraft" run --clock realtime --duration "$duration" --bus "soak-$$" \
    --out "$dir/soak.mcap" --force ${SOAK_ARGS:-} >"$dir/run.out" 2>"$dir/run.err" &
launcher=$!
trap 'kill -INT "$launcher" 2>/dev/null || true; wait "$launcher" 2>/dev/null || true' INT TERM

rss_of() { awk '/^VmRSS:/ { print $2 }' "/proc/$1/status" 2>/dev/null || true; }

start=$(date +%s.%N)
while kill -0 "$launcher" 2>/dev/null; do
    t=$(awk -v s="$start" -v n="$(date +%s.%N)" 'BEGIN { printf "%.1f", n - s }')
    children=$(cat /proc/"$launcher"/task/*/children 2>/dev/null || true)
    phase=run
    [[ -z ${children// /} ]] && phase=final
    r=$(rss_of "$launcher")
    [[ -n $r ]] && echo "$t,$launcher,launcher,$phase,$r" >>"$samples"
    for c in $children; do
        # The component's name is the argument after `component`.
        name=$(tr '\0' ' ' <"/proc/$c/cmdline" 2>/dev/null | awk '{ for (i = 1; i < NF; i++) if ($i == "component") { print $(i + 1); exit } }')
        r=$(rss_of "$c")
        [[ -n $r && -n $name ]] && echo "$t,$c,$name,$phase,$r" >>"$samples"
    done
    sleep "$interval"
done
set +e
wait "$launcher"
status=$?
set -e
trap - INT TERM
wall=$(awk -v s="$start" -v n="$(date +%s.%N)" 'BEGIN { printf "%.0f", n - s }')

echo "run exited $status after $wall s wall; its summary:"
sed 's/^/  | /' "$dir/run.out"
[[ $status -eq 0 ]] || { echo "run stderr (last lines):"; tail -n 20 "$dir/run.err" | sed 's/^/  | /'; }

# Per process: samples of the running phase from the end of the warm-up on; the slope is a
# least-squares fit of RSS on time. The launcher's peak also covers its final phase (it
# reads the log back for the summary after the components exit).
awk -F, -v warmup="$warmup" -v bound="$bound" '
NR == 1 { next }
{
    p = $3
    if (!(p in seen)) { seen[p] = 1; order[++np] = p }
    if ($5 > peak[p]) peak[p] = $5
    if ($4 != "run" || $1 < warmup) next
    if (!(p in first)) { first[p] = $5; t0[p] = $1 }
    last[p] = $5; t1[p] = $1
    n[p]++; sx[p] += $1; sy[p] += $5; sxx[p] += $1 * $1; sxy[p] += $1 * $5
}
END {
    printf "%-18s %7s %10s %10s %10s %10s %12s  %s\n", "process", "samples", "start KiB", "peak KiB", "end KiB", "growth", "slope KiB/h", "check"
    fail = 0
    for (i = 1; i <= np; i++) {
        p = order[i]
        if (n[p] < 2) { printf "%-18s %7d  too few samples after the warm-up\n", p, n[p]; fail = 1; continue }
        d = n[p] * sxx[p] - sx[p] * sx[p]
        slope = d > 0 ? (n[p] * sxy[p] - sx[p] * sy[p]) / d * 3600 : 0
        growth = last[p] - first[p]
        fitted = slope * (t1[p] - t0[p]) / 3600
        ok = (growth <= bound && fitted <= bound) ? "ok" : "GROWS"
        if (ok != "ok") fail = 1
        printf "%-18s %7d %10d %10d %10d %+10d %+12.1f  %s\n", p, n[p], first[p], peak[p], last[p], growth, slope, ok
    }
    printf "bound: growth and fitted growth over the window <= %d KiB per process\n", bound
    exit fail
}' "$samples" && rss_ok=0 || rss_ok=1

if [[ $status -ne 0 ]]; then
    echo "soak: FAIL (the run exited $status)"
    exit 1
fi
if [[ $rss_ok -ne 0 ]]; then
    echo "soak: FAIL (RSS grew beyond the bound, or too few samples)"
    exit 1
fi
echo "soak: ok"
