#!/usr/bin/env bash
# Produces, or continues, the shipped trained models: the data sets (1000 light fields at
# 64 x 64 per scene, seed 0) and every model's training, in rounds of a few epochs over all
# models so each makes progress; every step resumes where an interrupted run stopped (`lfsn
# dataset` keeps finished shards, `lfsn train --resume` its checkpoint). Run it again to go on.
#
#   tools/train-models.sh [ROUNDS...]      (default rounds: 5 10 15 20 30 epochs)
#
# Work files (data sets, checkpoints, curves) go to $LFSN_TRAIN_DIR (default: ./train-work);
# after each training step the f16 weights and the curve are copied into models/.
set -euo pipefail
cd "$(dirname "$0")/.."

work=${LFSN_TRAIN_DIR:-train-work}
rounds=("$@")
[ ${#rounds[@]} -gt 0 ] || rounds=(5 10 15 20 30)
cargo build --release
lfsn=target/release/lfsn
mkdir -p "$work" models

# scene:model pairs, the demo's model first.
runs=(phantom-head:direct mni-head:direct mni-head:orvi mni-head:ervi mni-gi:direct mni-gi:orvi mni-gi:ervi)

# A finished data set is kept as it is (`lfsn dataset` skips complete shards).
for scene in phantom-head mni-head mni-gi; do
    "$lfsn" dataset --scene "$scene" --count 1000 --size 64 --seed 0 --out "$work/$scene-64"
done

for epochs in "${rounds[@]}"; do
    for run in "${runs[@]}"; do
        scene=${run%%:*}
        model=${run##*:}
        out="$work/$scene-$model.safetensors"
        resume=()
        [ -f "${out%.safetensors}.ckpt.safetensors" ] && resume=(--resume)
        "$lfsn" train --data "$work/$scene-64" --model "$model" --epochs "$epochs" --batch 4 \
            --seed 1 --out "$out" "${resume[@]}"
        cp "$out" "${out%.safetensors}.curve.csv" "${out%.safetensors}.curve.png" models/
    done
done
