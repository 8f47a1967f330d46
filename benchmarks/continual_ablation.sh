#!/bin/bash
# Which of a continual round's two changes moves SWIM's success: the aggregated R_D (the evaluation's episodes
# joined to the collected ones) or W's extra fine-tuning on it? Deploys the four combinations of (round-0 or
# round-1 W) x (collected or aggregated R_D) from a finished `swim run` folder, 25 trials each (docs/run-log.md).
#
#   bash benchmarks/continual_ablation.sh RUN ROBOT TASK...     e.g.
#   bash benchmarks/continual_ablation.sh runs/quick3/seed-0 stretch dishwasher drawer
set -euo pipefail
[ $# -ge 3 ] || { sed -n 2,7p "$0"; exit 2; }
R=$1/stages ROBOT=$2
shift 2
S="${PYTHON:-python} -m swim deploy"
for T in "$@"; do
  for W in finetune round1-finetune; do
    for RD in collected aggregated; do
      eps=("$R/collect-$T")
      [ "$RD" = aggregated ] && eps+=("$R/deploy-swim-$T/episodes")
      $S --task "$T" --affordance "$R/affordance" --world-model "$R/$W-$ROBOT" --episodes "${eps[@]}" \
         --trials 25 --preset quick --json |
        python -c "import json, sys; d = json.load(sys.stdin); print(sys.argv[1], sys.argv[2], sys.argv[3], d['success_rate'], d.get('plan_sources'))" "$T" "$W" "$RD"
    done
  done
done
