# paper: the paper's settings (Gao et al. 2021, and the authors' code where the paper is silent):
# 224 px encoder input, background 192/256/320 px at 1920 px width (scaled to the image), 16
# negatives, K = 6, stride 3 on the bottom half, 50/100/80 training frames for A/B/C. Meant for a GPU;
# on a CPU it starts and runs, but training takes hours.
name: paper
description: "The paper's settings (224 input, 16 negatives, K=6, stride 3, 50/100/80 training frames), 640x360 frames; meant for a GPU."
data:
  seed: 0
  width: 640
  height: 360
  subsets: {A: 300, B: 400, C: 360}
  train_frames: {A: 50, B: 100, C: 80}
  test_frames: {A: 30, B: 30, C: 30}
  drives:                   # validation and test drives through other worlds (splits by place)
    val: {seed: 1, frames: 60}
    test: {seed: 2, frames: 60}
parameters:                 # names and defaults: offroadlib/config.py, StudyParameters
  seed: 0
  seeds: [0, 1, 2]          # training seeds of the main model: headline numbers are mean ± std over them
  device: auto
  bf16: "off"
  variant: BG256
  fg_size_1920: 64         # foreground clip side at 1920 px width, scaled to the frames (paper 64)
  input_size: 224
  n_neg: 16
  batch_size: 16
  steps: 20000
  lr: 0.001                 # Adam (the library's optimiser; the paper names none)
  tau: 0.07                 # InfoNCE temperature
  dim: 128                   # embedding dimension of the encoder
  K: 6
  k_sweep: [2, 3, 4, 5, 6, 7, 8, 9, 10]
  stride: 3
  segmentation_path: fast
  distill_steps: 1000
  n_seg_frames: 20
  map_cell_m: 0.25
  map_size_m: 80.0
  cross_variants: [base, base_DA, BG192, BG256, BG320]
  cross_steps: 20000
  cross_seeds: [0, 1, 2]      # training seeds per cross-scene variant (bootstrap intervals over frames and seeds)
  cross_n_neg: 16
  cross_batch_size: 16
  cross_seg_frames: 10        # held-out frames per subset segmented for the pixel mIoU table
  real_data_dir: ../shared/data
  real_steps: 5000
  real_test_sequences: [trail-6, trail-9, village, park-2]   # RUGD sequences held out (the rest train)
  real_stride_1920: 6       # segmentation stride on real frames, at 1920 px width
  recipe: ""                # notebooks 02 and 08: "" trains `variant` with the sizes above; a profile name (real) runs its recipe
  recipe_overrides: {}      # values of that recipe changed (as `train --set` does)
  recipe_ablation: {}       # notebooks 02 and 03: the same seeds trained again with these recipe values changed, scored beside
  superpixels: ""           # notebook 04: "" off, slic or felzenszwalb: pixel scores also after superpixel refinement
