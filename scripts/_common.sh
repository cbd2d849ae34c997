# Shared by the reproducibility scripts: run jobs of the paper profile into one store
# (finished jobs are skipped, so scripts can share it), then rebuild the report.
# Usage inside a script: run_paper [run-all filters...]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${UAVBENCH_OUT:-runs/paper}"
run_paper() {
  python -m uavbench run-all --profile paper --out "$OUT" --no-report "$@" || status=$?
  python -m uavbench report "$OUT"
  return "${status:-0}"
}
