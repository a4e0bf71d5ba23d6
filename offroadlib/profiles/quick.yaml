# quick: the default of `make study`: the whole study, synthetic data generation included, in
# <= 15 minutes on 2 CPU cores with bf16 autocast (see the bf16 line). Smaller images, encoder input and
# fewer steps than the paper; the cross-scene variants train shorter than the main model (the report
# shows each training's length).
name: quick
description: "make study: 320x180 synthetic frames in separate train / validation / test drives, 32 px encoder input, 16 negatives (8 for the cross-scene variants), 32 queries a step, CPU training of 400 steps (cosine lr, weight average) for each of 3 seeds of the main model and 60 steps of 16 queries for each of 2 seeds per cross-scene variant, a distilled dense student for the fast path; bf16 autocast where the CPU has it; the whole study in about 11-13 min on 2 cores with bf16, 18-20 min without."
data:
  seed: 0
  width: 320
  height: 180
  subsets: {A: 30, B: 30, C: 30}
  train_frames: {A: 8, B: 10, C: 10}   # ~ the paper's 50/100/80 scaled down
  test_frames: {A: 6, B: 6, C: 6}
  drives:                   # validation and test drives through other worlds (splits by place)
    val: {seed: 1, frames: 8}
    test: {seed: 2, frames: 10}
parameters:                 # names and defaults: offroadlib/config.py, StudyParameters
  seed: 0
  seeds: [0, 1, 2]          # training seeds of the main model: headline numbers are mean ± std over them
  device: auto
  bf16: "auto"             # bf16 autocast where the CPU has it: fits 15 min; fp32 took 18-20 min (quick_budget.py)
  variant: BG256
  fg_size_1920: 96         # foreground clip side at 1920 px width, scaled to the frames (paper 64)
  input_size: 32
  n_neg: 16           # paper 16; chosen on A's old same-drive test frames (README), seeds 0/1/2: 8 -> 0.981/0.972/0.946, 16 -> 0.987/0.954/0.974
  batch_size: 32            # queries per step; chosen on A's old same-drive test frames (README), seed 0, 8 negatives: 16 -> 0.948, 32 -> 0.981
  steps: 400               # per seed (1500 with one seed, then 500 x 3 seeds: 18.8 min in all, over the 15-minute budget)
  lr: 0.001                 # Adam (the library's optimiser; the paper names none)
  tau: 0.07                 # InfoNCE temperature
  dim: 64                   # embedding dimension of the encoder
  K: 6
  k_sweep: [2, 3, 4, 5, 6, 7, 8, 9, 10]
  stride: 6
  segmentation_path: fast
  distill_steps: 600         # dense student for the fast path (notebook 04); 0: batched exact encoder
  n_seg_frames: 6
  map_cell_m: 0.5
  map_size_m: 60.0
  cross_variants: [base, base_DA, BG192, BG256, BG320]
  cross_steps: 60           # per seed and variant, 16 queries a step (was 120 x 8 queries: the same queries, in fewer, cheaper steps)
  cross_seeds: [0, 1]      # training seeds per cross-scene variant (bootstrap intervals over frames and seeds)
  cross_n_neg: 8       # negatives per query for the cross-scene variants
  cross_batch_size: 16
  cross_seg_frames: 1        # held-out frames per subset segmented for the pixel mIoU table (was 2; budget)
  real_data_dir: ../shared/data
  real_steps: 200           # was 300 (budget)
  real_test_sequences: [trail-6, trail-9, village, park-2]   # RUGD sequences held out (the rest train)
  real_stride_1920: 24       # segmentation stride on real frames, at 1920 px width
  recipe: ""                # notebooks 02 and 08: "" trains `variant` with the sizes above; a profile name (real) runs its recipe
  recipe_overrides: {}      # values of that recipe changed (as `train --set` does)
  recipe_ablation: {}       # notebooks 02 and 03: the same seeds trained again with these recipe values changed, scored beside
  superpixels: ""           # notebook 04: "" off, slic or felzenszwalb: pixel scores also after superpixel refinement
