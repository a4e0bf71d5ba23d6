# tiny: for CI. A few small frames, a few training steps; the whole study in ~3-4 minutes on 2 cores.
# The numbers show that every step runs end to end, not how well the method works; the main model
# trains just long enough that the orderings tests/test_study.py asserts (trained > random init) hold.
name: tiny
description: "CI profile: a few 160x96 frames per subset, a few training steps; checks that every notebook runs, not accuracy."
data:                       # synthetic subsets, generated into --data when absent
  seed: 0
  width: 160
  height: 96
  subsets: {A: 8, B: 6, C: 6}         # frames per subset
  train_frames: {A: 3, B: 2, C: 2}    # frames carrying training anchors
  test_frames: {A: 2, B: 2, C: 2}     # frames carrying evaluation anchors (the rest: unannotated drive)
  drives:                   # validation and test drives through other worlds (splits by place)
    val: {seed: 1, frames: 3}
    test: {seed: 2, frames: 3}
parameters:                 # plain values handed to the notebooks (each takes those it declares; names and defaults: offroadlib/config.py, StudyParameters)
  seed: 0
  seeds: [0, 1]          # training seeds of the main model: headline numbers are mean ± std over them
  device: auto
  bf16: "off"
  variant: BG256            # the main model of notebooks 02-06 (base, base_DA, BG192, BG256, BG320)
  fg_size_1920: 96         # foreground clip side at 1920 px width, scaled to the frames (paper 64)
  input_size: 32            # encoder input (paper 224)
  n_neg: 4            # paper 16
  batch_size: 8             # enough steps x queries that training must beat random init (tests/test_study.py)
  steps: 40
  lr: 0.001                 # Adam (the library's optimiser; the paper names none)
  tau: 0.07                 # InfoNCE temperature
  dim: 16                   # embedding dimension of the encoder
  K: 4                      # paper 6
  k_sweep: [2, 3, 4]
  stride: 8                 # segmentation window stride (paper 3)
  segmentation_path: fast   # fast (dense) | exact (one window per stride block, the paper's)
  distill_steps: 4           # dense student steps (notebook 04)
  n_seg_frames: 2
  map_cell_m: 0.5
  map_size_m: 40.0
  cross_variants: [base, BG256]
  cross_steps: 4
  cross_seeds: [0, 1]      # training seeds per cross-scene variant (bootstrap intervals over frames and seeds)
  cross_n_neg: 4
  cross_batch_size: 4
  cross_seg_frames: 1        # held-out frames per subset segmented for the pixel mIoU table
  real_data_dir: ../shared/data
  real_steps: 4
  real_test_sequences: [trail-9, village]   # RUGD sequences held out (the rest train)
  real_stride_1920: 64       # segmentation stride on real frames, at 1920 px width
  recipe: ""                # notebooks 02 and 08: "" trains `variant` with the sizes above; a profile name (real) runs its recipe
  recipe_overrides: {}      # values of that recipe changed (as `train --set` does)
  recipe_ablation: {}       # notebooks 02 and 03: the same seeds trained again with these recipe values changed, scored beside
  superpixels: ""           # notebook 04: "" off, slic or felzenszwalb: pixel scores also after superpixel refinement
