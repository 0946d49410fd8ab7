#!/usr/bin/env bash
# Metrics JSON of the paper's cases (2 backends x 2 paths x push/no push x 3 controllers, the paper's
# exact start), two at a time: run it on two trees and compare with benchmarks/compare_metrics.py to
# show a refactoring leaves every number bit-identical.
# usage: benchmarks/paper_cases.sh VENV_BIN OUTDIR
set -euo pipefail
B=$1; O=$2; mkdir -p "$O"
for be in mujoco kinematic; do for p in circle infinity; do for d in paper none; do for c in anfis-mpc mpc feedforward; do
  "$B/mecanum-sim" rollout --backend $be --path $p --disturbance $d --controller $c --randomization none \
    --no-record --quiet --metrics-json - > "$O/${be}_${p}_${d}_${c}.json" 2>/dev/null &
  while [ "$(jobs -r | wc -l)" -ge 2 ]; do sleep 0.2; done
done; done; done; done; wait
