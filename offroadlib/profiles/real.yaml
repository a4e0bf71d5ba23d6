# real: the study on real camera-only frames (default ycor_dev, RUGD beside it, from real_data_dir).
# Simulated annotator (20 clicks, class-groups table) on ~10 % of the frames, all of them in the
# train groups; the other train frames are unlabelled (used by the self-supervised pretraining);
# validation and test are other near-duplicate groups (YCOR) / sequences (RUGD).
# `recipe` is the training vocabulary of offroadlib.method.recipe.Recipe (train --profile real reads it).
# Not yet a notebook profile of `make study` (issue 14 left that open): the study on these frames is
# docs/experiments/real_recipe.py (validation sweep, then test), which runs this recipe.
name: real
description: "real camera-only frames: YCOR (train / val / test by near-duplicate group, 10 % of frames annotated), RUGD beside it (by sequence); pretraining on all train frames, anchors fine-tuning, K = 6."
recipe:
  clip_1920: 96.0          # clip side at 1920 px width (the simulated annotator's box; paper 64)
  bg_scale: 4.0
  jitter_1920: 30.0
  input_size: 32
  arch: alexnet_s2         # conv1 stride 2: conv3-conv5 on 3x3 maps at 32 px input
  width: 0.5
  dim: 64
  steps: 200
  batch_size: 16
  n_neg: 8
  lr: 0.001
  tau: 0.07
  pretrain_steps: 200
  pretrain_batch: 64
  pretrain_tau: 0.1
  pretrain_shift: 0.5
  hue: 0.05
  K: 6
  seed: 0
  bf16: auto
  device: auto
  num_threads: 2
real:                      # the real-frames data (offroadlib.study.real_data.prepare_ycor / prepare_rugd)
  real_data_dir: ../shared/data
  annotated_fraction: 0.1
  per_frame: 20
  seeds: [0, 1, 2]
  rugd_val_sequences: [trail-3, trail-12, trail-14]
  rugd_test_sequences: [trail-6, trail-9, village, park-2]
  real_stride_1920: 24
