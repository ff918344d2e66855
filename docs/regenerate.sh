#!/usr/bin/env bash
# Regenerate the scorecards and figures under docs/ that the pages quote.
#   bash docs/regenerate.sh
# Run it after a change of the protocol (halfquad_gym.benchmark.PROTOCOL_VERSION), then update the
# figures the prose quotes; the tables are quoted anew at the end.
set -euo pipefail
export OMP_NUM_THREADS=1
base=(pd lqr lqi kalman-lqi mpc pretrained)
for p in ideal lab randomized; do
  halfquad compare --policies "${base[@]}" --profile "$p" --out "docs/$p"
done
halfquad compare --policies "${base[@]}" pretrained-aero2 --profile aero2 --out docs/aero2
halfquad compare --policies "${base[@]}" --profile lab --extended --out docs/compare/lab
halfquad compare --policies "${base[@]}" --profile randomized --extended --out docs/compare/randomized
# the pages' quotes of those scorecards (docs/quote_scorecards.py)
python docs/quote_scorecards.py
