#!/usr/bin/env bash
# The default scenario on the direct bench against the loopback with the GUIDED
# commands flown (`updraft run --mavlink-loopback --mavlink-command`), seeds 1..N
# (600 s, lockstep): each run's summary figures, then mean ± σ per bench and the
# difference. Usage: scripts/mavlink_loopback_compare.sh N OUT_DIR [UPDRAFT]
set -euo pipefail
n=${1:?number of seeds}
out=${2:?output directory}
bin=${3:-target/release/updraft}
mkdir -p "$out"
for s in $(seq 1 "$n"); do
  for mode in direct loopback; do
    f="$out/$mode-$s.json"
    [ -s "$f" ] && continue
    extra=()
    [ "$mode" = loopback ] && extra=(--mavlink-loopback --mavlink-command)
    "$bin" run --seed "$s" --json --bus "cmp-$$" --out "$out/run.mcap" --force \
      "${extra[@]}" >"$f.tmp" 2>"$out/$mode-$s.err"
    mv "$f.tmp" "$f"
  done
done
rm -f "$out/run.mcap"
python3 - "$out" "$n" <<'PY'
import json, statistics as st, sys
out, n = sys.argv[1], int(sys.argv[2])
figs = {
    "localization error (m)": lambda j: j["loc_err_m"]["mean"],
    "strength error (W)": lambda j: j["strength_err_w"]["mean"],
    "locked fraction": lambda j: j["locked_fraction"],
    "time to lock (s)": lambda j: j["lock_time_s"],
    "Ėa residual RMS (W)": lambda j: j["energy_residual_w"]["rms"] if isinstance(j["energy_residual_w"], dict) else j["energy_residual_w"],
    "altitude gain (m)": lambda j: j["climb"]["altitude_gain_m"],
}
runs = {m: [json.load(open(f"{out}/{m}-{s}.json")) for s in range(1, n + 1)] for m in ("direct", "loopback")}
print(f"| figure ({n} seeds) | direct | loopback | difference |")
print("|---|---|---|---|")
for name, f in figs.items():
    v = {m: [f(j) for j in runs[m] if f(j) is not None] for m in runs}
    md, ml = st.mean(v["direct"]), st.mean(v["loopback"])
    sd = st.pstdev(v["direct"]); sl = st.pstdev(v["loopback"])
    print(f"| {name} | {md:.3f} ± {sd:.3f} | {ml:.3f} ± {sl:.3f} | {100*(ml-md)/md:+.1f} % |")
    if name.startswith("localization"):
        print(f"| localization error, median of the runs (m) | {st.median(v['direct']):.3f} | {st.median(v['loopback']):.3f} | {100*(st.median(v['loopback'])-st.median(v['direct']))/st.median(v['direct']):+.1f} % |")
locked = {m: sum(1 for j in runs[m] if j["locked"]) for m in runs}
print(f"| locked at the end | {locked['direct']} / {n} | {locked['loopback']} / {n} | |")
PY
