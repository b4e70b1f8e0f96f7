#!/usr/bin/env bash
# The whole-tank policy in models/tank/ (models/README.md, docs/results.md 9), from nothing:
# the curriculum of issue 17 as it was run, step by step, in runs/i15/B12, runs/i17/warm and
# runs/i17/cont (the paths the configs name their starts by: a checkpoint records its config,
# so other paths would give the same weights in other bytes).
#   0. the `full` preset's dataset and surrogate, and stage 1 of its seed 2 (the ahead tasks);
#   1. full_tank_warm: stage 1 and the refinement on the whole tank, started from that policy;
#   2. full_tank_cont: the same again from step 1's refined policy, seeds 0 and 1 side by side;
#   3. the seed chosen as `pdfs train all --seeds` chooses (the validation, docs/training.md);
#   4. its checkpoint exported into models/tank/ (the calibration on its own rollouts).
# Every step reads the one dataset and surrogate of step 0 (the same bytes each config's own
# dataset and surrogate stages write: task.distribution does not change them). 24 minutes on a
# 2-core AMD EPYC (AVX-512 with VNNI), 2026-12-25 11:32-11:56 UTC, where the two seeds validated
# to 0.600 and 0.522 as in the run of docs/results.md 9 (six seeds); torch is slower per core on
# some machines (the refinement's rounds about 3x on a 2-core Intel Xeon without VNNI).
# Usage: bash scripts/train_tank_policy.sh
set -euo pipefail
cd "$(dirname "$0")/.."
P=.venv/bin/pdfs
PY=.venv/bin/python
CFG=training/pdfs_train/configs
B=runs/i15/B12
R=runs/i17

mkdir -p "$B/seeds/seed_2" "$R/warm"
$P train dataset --config full --out "$B" --workers 2
$P train surrogate --config full --out "$B"
shared() { cp "$B/dataset.npz" "$B/surrogate.pt" "$1/"; }
shared "$B/seeds/seed_2"
$P train pretrain --config full --seed 2 --out "$B/seeds/seed_2"

shared "$R/warm"
$P train pretrain --config $CFG/full_tank_warm.toml --out "$R/warm"
$P train refine --config $CFG/full_tank_warm.toml --out "$R/warm" --workers 2

for s in 0 1; do
    d=$R/cont/seeds/seed_$s
    mkdir -p "$d"
    shared "$d"
    ( $P train pretrain --config $CFG/full_tank_cont.toml --seed $s --out "$d" &&
      $P train refine --config $CFG/full_tank_cont.toml --seed $s --out "$d" --workers 1 ) > "$d/train.log" 2>&1 &
done
wait

chosen=$($PY - $CFG/full_tank_cont.toml "$R/cont" <<'EOF'
import json, sys
from pathlib import Path
from pdfs_train import multiseed
from pdfs_train.config import load_config
cfg_file, out = sys.argv[1], Path(sys.argv[2])
cfg_dict = load_config(cfg_file).to_dict()
summaries = {}
for seed in (0, 1):
    d = out / "seeds" / f"seed_{seed}"
    val = multiseed.validate_seed(cfg_dict, seed, (d / "policy_refine.pt").read_bytes())["validation"]
    (d / "validation.json").write_text(json.dumps(val, indent=1, default=float))
    rep = json.loads((d / "report.json").read_text())
    summaries[seed] = multiseed.seed_summary(rep, val)
    print(f"seed {seed}: validation success {val['success']:.3f}", file=sys.stderr)
print(multiseed.choose(summaries, cfg_dict["select"]["rule"]))
EOF
)
echo "chosen seed $chosen" >&2

mkdir -p models/tank/checkpoints
CKPT=models/tank/checkpoints/pdfs_full_tank_cont_seed$chosen.pt
cp "$R/cont/seeds/seed_$chosen/policy_refine.pt" "$CKPT"
$PY -m pdfs_train.export.calibration "$CKPT" --out models/tank/calibration.npy
$P export "$CKPT" --out models/tank --calibration models/tank/calibration.npy
