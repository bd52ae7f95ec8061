#!/usr/bin/env bash
# The engine against ONNX Runtime in pairs: for each batch, ROUNDS rounds of one engine run
# (`profile_forward PRESET B SECS network`) immediately followed by one ORT run of the same
# preset and batch (`ort_bench.py --files PRESET_bB`), both one thread. Each pair shares its
# seconds on the host, so its ratio holds when the shared VM's speed moves between minutes (or
# flips between two speeds, as it did on 2026-12-23), which a bench-then-ORT session cannot see.
#
#   benches/paired.sh                       # small preset, batches 1 8 32 64, 8 rounds
#   PRESET=paper BATCHES="8 64" benches/paired.sh
#   FULL=1 benches/paired.sh                # the engine on scenes with every slot filled
#
# Environment: ROUNDS (8), SECS (1.5 per run), LANECAST_ORT_DIR and ORT_VENV as for run-all.sh.
# Prints per batch both medians of medians, the median of the pair ratios and their range, and
# the median over the steady pairs: those whose engine and ORT runs were both within 1.25x of
# their batch's fastest (in a pair where one run is slower than that, the host changed speed
# between the two).
set -euo pipefail
source "$(dirname "$0")/ort-env.sh"
preset=${PRESET:-small}
batches=${BATCHES:-1 8 32 64}
rounds=${ROUNDS:-8}
secs=${SECS:-1.5}

cargo build --release -q -p lanecast-benches --example profile_forward
bin=$root/target/release/examples/profile_forward
ort_venv

echo "pairs of $preset network runs (engine, then ORT), $rounds rounds, ${secs} s each, FULL=${FULL:-0}, $(date -u +%H:%M) UTC"
for b in $batches; do
  [ -f "$ref/${preset}_b$b.onnx" ] || { echo "no ORT file ${preset}_b$b.onnx: batch $b skipped" >&2; continue; }
  for _ in $(seq "$rounds"); do
    engine=$("$bin" "$preset" "$b" "$secs" network | sed -n 's/.*median \([0-9.]*\) ms.*/\1/p')
    ort=$("$venv/bin/python" "$ref/ort_bench.py" --threads 1 --budget-s "$secs" --files "${preset}_b$b" |
      python3 -c 'import json, sys; print(json.loads(sys.stdin.read())["median_ms"])')
    echo "$b $engine $ort"
  done
done | python3 -c '
import statistics, sys
pairs = {}
for line in sys.stdin:
    b, e, o = line.split()
    pairs.setdefault(int(b), []).append((float(e), float(o)))
print("| batch | engine (median of medians, ms) | ORT | engine / ORT, median of pairs | pair range | steady pairs | engine / ORT, steady pairs |")
print("|---|---|---|---|---|---|---|")
for b, ps in pairs.items():
    med = statistics.median
    r = sorted(e / o for e, o in ps)
    lo_e, lo_o = min(e for e, _ in ps), min(o for _, o in ps)
    steady = sorted(e / o for e, o in ps if e < 1.25 * lo_e and o < 1.25 * lo_o)
    s = f"**{med(steady):.2f}**" if steady else "-"
    print(f"| {b} | {med([e for e, _ in ps]):.3g} | {med([o for _, o in ps]):.3g} | {med(r):.2f} | "
          f"{r[0]:.2f}-{r[-1]:.2f} | {len(steady)} of {len(ps)} | {s} |")
'
