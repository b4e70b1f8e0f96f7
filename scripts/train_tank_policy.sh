#!/usr/bin/env bash
# The whole-tank policy in models/tank/ (models/README.md, docs/results.md 9), from nothing:
# the curriculum of issue 17 as it was run, step by step, in runs/i15/B12, runs/i17/warm and
# runs/i17/cont (the paths the configs name their starts by: a checkpoint records its config,
# so other paths would give the same weights in other bytes).
#   0. the `full` preset's dataset and surrogate, and stage 1 of its seed 2 (the ahead tasks);
#   1. full_tank_warm: stage 1 and the refinement on the whole tank, started from that policy;
#   2. full_tank_cont: the same again from step 1's refined policy, `pdfs train all --seeds 0-1`
#      (its own dataset and surrogate stages, the same bytes as step 0's: task.distribution does
#      not change them; the two seeds side by side; the validation's choice, docs/training.md);
#   3. the chosen seed's checkpoint exported into models/tank/ (the calibration on its own rollouts).
# Steps 0 and 1 read the one dataset and surrogate of step 0. About 42 minutes on a 2-core AMD
# EPYC (AVX-512 with VNNI), 2026-12-25: steps 0-1 14 min, step 2 28 min (of which its evaluate
# stage, every controller on the tank's tasks, 17 min), where the two seeds validated to 0.600
# and 0.522 as in the run of docs/results.md 9 (six seeds) and the chosen checkpoint's tensors
# are those of models/tank/ (only its recorded git_rev differs); torch is slower per core on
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

$P train all --config $CFG/full_tank_cont.toml --seeds 0-1 --workers 2 --out "$R/cont"

mkdir -p models/tank/checkpoints
chosen=$($PY -c 'import json, sys; print(json.load(open(sys.argv[1]))["chosen"]["seed"])' "$R/cont/report.json")
CKPT=models/tank/checkpoints/pdfs_full_tank_cont_seed$chosen.pt
cp "$R/cont/policy_refine.pt" "$CKPT"
$PY -m pdfs_train.export.calibration "$CKPT" --out models/tank/calibration.npy
$P export "$CKPT" --out models/tank --calibration models/tank/calibration.npy
