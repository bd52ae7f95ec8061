# Sourced by run-all.sh and paired.sh: moves to the repository root and sets `root`, `ref` (the
# folder of ONNX Runtime's reference: LANECAST_ORT_DIR, default ../shared/bench-reference beside
# the repository) and `venv` (ORT_VENV, default /tmp/ortvenv); `ort_venv` makes the venv with
# onnxruntime and numpy on first use.
cd "$(dirname "${BASH_SOURCE[0]}")/.."
root=$(pwd)
ref=${LANECAST_ORT_DIR:-$root/../shared/bench-reference}
[ -f "$ref/ort_bench.py" ] || ref=/work/shared/bench-reference
venv=${ORT_VENV:-/tmp/ortvenv}

ort_venv() {
  if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv" && "$venv/bin/pip" install -q onnxruntime numpy
  fi
}
