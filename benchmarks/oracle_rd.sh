#!/bin/bash
# What limits SWIM's success when the data is not the problem: R_D = 25 successful (oracle) episodes per task,
# W fine-tuned on them from a pre-trained W, then SWIM (GMM + G proposals, CEM through W), SWIM with GMM
# proposals only, and BC-Affordance, 25 trials each at the quick planning sizes (docs/run-log.md).
#
#   bash benchmarks/oracle_rd.sh PRETRAINED_W G OUT [TASK...]      e.g. with a `swim run` folder R:
#   bash benchmarks/oracle_rd.sh R/stages/pretrain R/stages/affordance /tmp/oracle cabinet drawer
set -euo pipefail
[ $# -ge 3 ] || { sed -n 2,7p "$0"; exit 2; }
W0=$1 G=$2 O=$3
shift 3
TASKS=${*:-cabinet drawer}
S="${PYTHON:-python} -m swim"
mkdir -p "$O"
for T in $TASKS; do
  $S collect --task "$T" --policy oracle --episodes 25 --out "$O/rd_$T" --seed 0
  $S worldmodel finetune --episodes "$O/rd_$T" --init "$W0" --out "$O/W_$T" --preset quick --rewards none \
     --set train.iterations=6 --set train.batches_per_iteration=25 --set train.batch_size=12 > /dev/null
  common=(--task "$T" --episodes "$O/rd_$T" --trials 25 --preset quick --json)
  $S deploy "${common[@]}" --world-model "$O/W_$T" --affordance "$G" --set planning.reward_head_weight=0 > "$O/swim_$T.json"
  $S deploy "${common[@]}" --world-model "$O/W_$T" --set planning.reward_head_weight=0 \
     --set planning.affordance_proposals=0 --set planning.gmm_proposals=500 > "$O/swim_gmm_only_$T.json"
  $S deploy "${common[@]}" --agent bc_affordance > "$O/bc_$T.json"
  for k in swim swim_gmm_only bc; do
    python -c "import json, sys; d = json.load(open(sys.argv[1])); print(sys.argv[2], sys.argv[3], d['success_rate'], d.get('plan_sources'))" \
      "$O/${k}_$T.json" "$T" "$k"
  done
done
