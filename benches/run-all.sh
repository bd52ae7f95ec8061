#!/usr/bin/env bash
# Runs ONNX Runtime's reference (shared/bench-reference/ort_bench.py, one thread) and lanecast's
# benches in the same session, then prints the README tables with ratio columns.
#
#   benches/run-all.sh              # everything (about 15 minutes on 2 cores)
#   QUICK=1 benches/run-all.sh      # shorter criterion runs, forward + ORT only
#
# Environment: LANECAST_ORT_DIR (default ../shared/bench-reference beside the repo),
# ORT_VENV (default /tmp/ortvenv), and the benches' own LANECAST_BENCH_* variables.
set -euo pipefail
source "$(dirname "$0")/ort-env.sh"
out=${BENCH_OUT:-$root/target/bench-run}
mkdir -p "$out"
crit_args=()
if [ "${QUICK:-0}" = 1 ]; then crit_args=(--warm-up-time 1 --measurement-time 3); fi

echo "== building (release)"
cargo build --release -q -p lanecastd
cargo bench -q -p lanecast-benches --no-run 2>/dev/null

echo "== ONNX Runtime reference ($ref), one thread"
ort_venv
"$venv/bin/python" "$ref/ort_bench.py" --threads 1 | tee "$out/ort.jsonl"

echo "== forward (criterion, one thread)"
cargo bench -q -p lanecast-benches --bench forward -- "${crit_args[@]}" | tee "$out/forward.txt" | grep -E "^forward|time:" || true

# The shared VM's speed drifts by tens of percent within minutes: ONNX Runtime runs again after
# the forward bench, and the table compares against the faster of its two medians.
echo "== ONNX Runtime again, after the forward bench"
"$venv/bin/python" "$ref/ort_bench.py" --threads 1 | tee -a "$out/ort.jsonl"

if [ "${QUICK:-0}" != 1 ]; then
  echo "== training step"
  cargo bench -q -p lanecast-benches --bench train_step | tee "$out/train.txt" | grep -E "^train_step|time:" || true
  echo "== end to end through lanecastd, with the raw iceoryx2 round trip in the same run"
  LANECAST_BENCH_N=${LANECAST_BENCH_N:-5000} cargo bench -q -p lanecast-benches --bench latency | tee "$out/latency.txt"
fi

echo
echo "== README table (median ms; same session; ORT: the faster of its two runs)"
python3 - "$root/target/criterion" "$out/ort.jsonl" <<'PY'
import json, sys, pathlib
crit, ort_path = pathlib.Path(sys.argv[1]), sys.argv[2]
ort = {}
for line in open(ort_path):
    try:
        r = json.loads(line)
        key = (r["preset"], r["batch"])
        ort[key] = min(ort.get(key, r["median_ms"]), r["median_ms"])
    except (ValueError, KeyError):
        pass
def median(preset, what, b):
    p = crit / f"forward_{preset}" / what / str(b) / "new" / "estimates.json"
    if not p.exists():
        return None
    return json.load(open(p))["median"]["point_estimate"] / 1e6
flops = {"small": 26.91e6, "paper": 463.0e6}
def fmt(v, f="{:.3g}"):
    return "-" if v is None else f.format(v)
print("| preset | batch | candle | fast: network | fast: full predict | ORT | network / ORT | full / ORT | fast / candle | network GFLOP/s | sgemm same FLOPs | network / sgemm | network, all slots | all slots / ORT | all slots / sgemm |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
ratio = lambda x, y: None if x is None or y is None else x / y
for preset in ["small", "paper"]:
    for b in [1, 8, 32, 64]:
        c, n, f, s, a = (median(preset, w, b) for w in ["candle", "fast-network", "fast", "sgemm-same-flops", "fast-network-all-slots"])
        o = ort.get((preset, b))
        if n is None:
            continue
        gf = flops[preset] * b / (n * 1e-3) / 1e9
        print(f"| {preset} | {b} | {fmt(c)} | {fmt(n)} | {fmt(f)} | {fmt(o)} | {fmt(ratio(n, o), '{:.2f}')} | "
              f"{fmt(ratio(f, o), '{:.2f}')} | {fmt(ratio(f, c), '{:.2f}')} | {gf:.0f} | {fmt(s)} | {fmt(ratio(s, n), '{:.0%}')} | "
              f"{fmt(a)} | {fmt(ratio(a, o), '{:.2f}')} | {fmt(ratio(s, a), '{:.0%}')} |")
PY
