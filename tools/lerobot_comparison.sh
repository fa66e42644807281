#!/bin/bash
# One row-seed of the comparison in docs/results.md ("vrdemo against LeRobot's ACT and Diffusion
# Policy"): train one recipe on one dataset with one training seed, then the paper's test.
#
#   tools/lerobot_comparison.sh KIND STAGE DATASET SEED STEPS OUT [SKILL]
#
# KIND: act | diffusion (lerobot-train, the sizes below) | bc (vrdemo's BC pretraining alone,
# `--steps 0`) | ppo (vrdemo's default training, PPO + GAIL + BC). STEPS: lerobot-train's updates
# (ignored by bc and ppo). OUT gets train.log, train_seconds, eval/eval.json (vrdemo eval, 200 episodes
# x seeds 1241, 824, 3567) and, for the hand stage, eval-<step>/ for lerobot-train's earlier
# checkpoints. SKILL: the lift stage's hand skill (a hand.pt). vrdemo's runs keep their store in
# OUT/store. Every run uses one torch thread (OMP_NUM_THREADS=1), as the comparison ran two at a time.
# Then `vrdemo report record OUT*/eval/eval.json --train-seeds --name ROW --minutes ...` makes the row.
set -euo pipefail
KIND=$1 STAGE=$2 DATA=$3 SEED=$4 STEPS=$5 OUT=$6 SKILL=${7:-}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 WANDB_MODE=disabled OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
export VRDEMO_HOME=$OUT/store
mkdir -p "$OUT"
SKILL_ARGS=()
[ -n "$SKILL" ] && SKILL_ARGS=(--skill "$SKILL")
started=$(date +%s)
case $KIND in
  act)
    SIZE=(--policy.dim_model=128 --policy.n_heads=4 --policy.dim_feedforward=512 --policy.n_encoder_layers=2
          --policy.n_decoder_layers=1 --policy.n_vae_encoder_layers=2 --policy.chunk_size=20
          --policy.n_action_steps=10 --policy.optimizer_lr=1e-4) ;;
  diffusion)
    SIZE=(--policy.down_dims=[64,128,256] --policy.horizon=16 --policy.n_action_steps=8
          --policy.noise_scheduler_type=DDIM --policy.num_inference_steps=10) ;;
  bc|ppo)
    if [ "$STAGE" = hand ]; then
      TRAIN=(vrdemo train --stage hand --dataset "$DATA" --seed "$SEED")
    else
      TRAIN=(vrdemo finetune --stage lift --config policies/lift-many-demos.yaml --dataset "$DATA" --seed "$SEED" "${SKILL_ARGS[@]}")
    fi
    [ "$KIND" = bc ] && TRAIN+=(--steps 0)
    "${TRAIN[@]}" > "$OUT/train.log" 2>&1
    POLICY=$VRDEMO_HOME/policies/$STAGE/v1 ;;
  *) echo "unknown KIND $KIND (act, diffusion, bc, ppo)" >&2; exit 2 ;;
esac
if [ "$KIND" = act ] || [ "$KIND" = diffusion ]; then
  lerobot-train --policy.type="$KIND" --policy.device=cpu --policy.push_to_hub=false \
    --dataset.repo_id="local/vrdemo_$STAGE" --dataset.root="$DATA" --output_dir="$OUT/train" \
    --steps="$STEPS" --batch_size=32 --num_workers=0 --save_freq=$((STEPS / 4)) --log_freq=100 \
    --wandb.enable=false --seed="$SEED" "${SIZE[@]}" > "$OUT/train.log" 2>&1
  POLICY=$OUT/train/checkpoints/last/pretrained_model
fi
echo $(($(date +%s) - started)) > "$OUT/train_seconds"
vrdemo eval --stage "$STAGE" --policy "$POLICY" "${SKILL_ARGS[@]}" --out "$OUT/eval" > "$OUT/eval.log" 2>&1
if [ "$STAGE" = hand ] && [ -d "$OUT/train/checkpoints" ]; then
  for checkpoint in "$OUT"/train/checkpoints/0*; do
    step=$((10#$(basename "$checkpoint")))
    [ "$step" -lt "$STEPS" ] && vrdemo eval --stage hand --policy "$checkpoint/pretrained_model" --out "$OUT/eval-$step" > /dev/null
  done
fi
tail -n 12 "$OUT/eval.log"
