# real: `make study PROFILE=real`, the study on real camera-only frames: YCOR (default; train / val /
# test by near-duplicate group), RUGD beside it (by sequence), both from data.real_data_dir.
# Simulated annotator (20 clicks, class-groups table) on ~10 % of the YCOR frames, all of them in the
# train groups; the other train frames are unlabelled (used by the self-supervised pretraining).
# Notebook 02 trains the `recipe` below for each seed (what `train --profile real` runs; with
# `recipe_ablation` set, the same seeds again with those values changed); 03 scores
# YCOR's and RUGD's validation and test frames against K-means on the YCOR training anchors; 04
# segments YCOR test frames (with and without superpixels); 05 and 06 are skipped (no calibration,
# no LiDAR); 07 trains the paper's base and BG256 variants on each dataset and tests on the other;
# 08 trains the recipe on RUGD and tests it on RUGD, RELLIS and YCOR (the cross-dataset part).
# `recipe` is the training vocabulary of offroadlib.method.recipe.Recipe (train --profile real reads it).
name: real
description: "real camera-only frames: YCOR (train / val / test by near-duplicate group, 10 % of frames annotated), RUGD beside it (by sequence); recipe training per seed (anchor InfoNCE, no colour jitter, 160 px clips at 1920 px, then a whole-frame network from ImageNet weights whose features are the embedding), K = 6; cross-dataset variants and RUGD-trained recipe."
data:
  source: real
  real_data_dir: ../shared/data
  annotated_fraction: 0.1
  per_frame: 20
  seed: 0
  rugd_val_sequences: [trail-3, trail-12, trail-14]
  rugd_test_sequences: [trail-6, trail-9, village, park-2]
recipe:                     # chosen on validation only (YCOR val groups + RUGD val sequences, seed 0; README "Real frames")
  clip_1920: 160.0         # clip side at 1920 px width (paper 64); 96 -> 160: RUGD val ARI 0.695 -> 0.780, YCOR 0.424 -> 0.403 (weak colour jitter, 1000 steps)
  bg_scale: 4.0
  jitter_1920: 30.0
  input_size: 32
  arch: alexnet_s2         # conv1 stride 2: conv3-conv5 on 3x3 maps at 32 px input; the paper's alexnet at 64 px: val ARI 0.322 / 0.479 vs 0.360 / 0.578
  width: 0.5
  dim: 64
  steps: 300               # 300 vs 1000 (no colour jitter, clip 160): val ARI 0.426 / 0.740 vs 0.376 / 0.722
  batch_size: 16
  n_neg: 8
  lr: 0.001
  weight_decay: 0.0        # Adam's L2; 1e-4 and 1e-3: val ARI 0.564 / 0.567 vs 0.586 (3 seeds, AMD EPYC; README)
  tau: 0.07
  loss: info_nce           # eq. (1); supcon (every same-frame pair), tau 0.1: 0.611 on seeds 0-2, +0.008 [-0.016, +0.038] on 3-8
  pretrain_steps: 0        # off: with 300 steps of it (weak jitter, 1000 steps) val ARI 0.448 / 0.564 vs 0.424 / 0.695; the study's ablation trains every seed with it
  pretrain_batch: 64
  pretrain_tau: 0.1
  pretrain_shift: 0.5
  hue: 0.0                 # no colour jitter: colour tells terrain apart on real frames; val ARI 0.455 / 0.736 (none) vs 0.424 / 0.695 (0.1) vs 0.360 / 0.578 (0.4, the synthetic default)
  brightness: 0.0
  contrast: 0.0
  saturation: 0.0
  grey: 0.0
  hflip: 0.5               # flip probabilities of the anchor training (the authors' code); pretraining never flips vertically
  vflip: 0.5               # vflip 0: val ARI 0.472 vs 0.586 (3 seeds, AMD EPYC; README)
  rot90: 0.0               # a quarter turn; p 0.5: 0.486, p 0.25: 0.572
  blur: 0.0                # Gaussian blur's largest sigma (input px); 1.0: 0.534, 0.5: 0.458
  view_scales: [1.0, 1.5]  # each window embedded at 1x and 1.5x the clip, unit embeddings averaged; 3 seeds, val ARI YCOR 0.469 / RUGD 0.747 vs 0.423 / 0.687 with one view
  frame_steps: 600         # a whole-frame network beside the windows, embeddings side by side: fresh seeds 3-8, val ARI +0.041 [+0.012, +0.069] over windows alone (README); 0 turns it off
  frame_dim: 32
  frame_width: 512         # the frame resized to 512 px wide for it; 384 and 768: -0.016 / -0.024 (3 seeds, twentieth session)
  frame_crop_min: 0.4      # crops of 40-100 % of the frame; 15-100 %: 0.590 vs 0.584 for the network alone (3 seeds)
  frame_vflip: 0.0         # upside-down mirroring p 0.5: 0.543 vs 0.584 (the network alone, 3 seeds)
  frame_bf16: auto         # bf16 autocast where the CPU has it: val ARI +0.008 [-0.019, +0.033] vs fp32 (9 seeds), x1.35 training rate
  frame_backbone: lite0    # the network's stages from EfficientNet-Lite0's ImageNet weights (scratch: the eighteenth session's network)
  frame_backbone_lr: 0.1   # lite0's learning rate, times the head's
  frame_freeze: 0          # lite0's first stages kept at their ImageNet weights; 1 / 2 / 3: -0.044 / -0.033 / -0.026 on validation (seeds 0-2)
  frame_weight: 1.0        # the embedding is the network's alone (0.5: beside the windows), so no window is trained or distilled; lite0 + 1.0 vs the scratch pair: fresh seeds 9-14, YCOR val + RUGD's 12 non-test frames (README)
  K: 6
  seed: 0
  bf16: auto
  device: auto
  num_threads: 2
parameters:                 # plain values handed to the notebooks (names and defaults: offroadlib/config.py, StudyParameters)
  seed: 0
  seeds: [0, 1, 2]
  device: auto
  bf16: "off"
  recipe: real              # notebooks 02 and 08 train the recipe above (the sizes below are then for 07's variants)
  recipe_overrides: {}
  recipe_ablation: {}       # none by default (it cost 9 of runs/real5's 49 min). {frame_backbone: scratch, frame_weight: 0.5}: 02 trains every seed again as the twentieth session's recipe (the scratch network beside the windows), 03 scores both (README: runs/real5); {frame_steps: 0}: the windows alone; {pretrain_steps: 300}: the pretraining's worth (for windows that are trained: frame_weight < 1)
  variant: BG256
  fg_size_1920: 96
  input_size: 32
  n_neg: 8
  batch_size: 16
  steps: 200
  lr: 0.001
  tau: 0.07
  dim: 64
  K: 6
  k_sweep: [2, 3, 4, 5, 6, 7, 8, 9, 10]
  stride: 6                 # in pixels of the YCOR frames (1024 wide)
  segmentation_path: fast
  distill_steps: 300
  n_seg_frames: 6
  superpixels: slic
  map_cell_m: 0.5
  map_size_m: 60.0
  cross_variants: [base, BG256]
  cross_steps: 60
  cross_seeds: [0, 1]
  cross_n_neg: 8
  cross_batch_size: 16
  cross_seg_frames: 1
  real_data_dir: ../shared/data
  real_steps: 200
  real_test_sequences: [trail-6, trail-9, village, park-2]
  real_stride_1920: 24
