# %% [markdown]
# # 07 Cross-scene validation (paper Table II)
#
# Each of the five variants is trained on each subset and scored on the held-out frames of all three
# subsets: `base` (no augmentation, no background), `base_DA` (augmentation), and `BG192/256/320`
# (augmentation plus a background window 3, 4 or 5 times the clip). The paper's claim is that the
# background context makes the features transfer better to other scenes. The two baselines
# (random-init encoder, hand-made features) go through the same clustering and scoring.
#
# Every cell is scored on the test subset's **new drive** (another world), averaged over the training
# seeds `cross_seeds`; rankings are read from bootstrap intervals over frames and seeds.
#
# Our data are not the paper's: three synthetic subsets with their own styles, smaller images and far
# shorter CPU training (see the training lengths below), so compare the *pattern* of the table, not
# the digits.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml", "data/B/manifest.yaml", "data/C/manifest.yaml"]
seed = 0
cross_seeds = [0, 1]
device = "auto"
bf16 = "off"
fg_size_1920 = 96
input_size = 64
cross_n_neg = 16
cross_batch_size = 16
cross_steps = 120
lr = 0.001
tau = 0.07
dim = 128
K = 6
k_sweep = [2, 3, 4, 5, 6, 7, 8, 9, 10]
stride = 6
segmentation_path = "fast"
cross_variants = ["base", "base_DA", "BG192", "BG256", "BG320"]
cross_seg_frames = 2

# %%
import numpy as np
from IPython.display import Markdown, display

from offroadlib import plots
from offroadlib.study import cross_scene, pipeline, present, RunDir, write_metrics

subsets = pipeline.load_manifests(manifests)

# %% [markdown]
# ## Train and score every (variant, training subset)

# %%
res = cross_scene.run_cross_scene(
    subsets, cross_variants, RunDir(run_dir).cross_scene, fg_size_1920=fg_size_1920, input_size=input_size,
    n_neg=cross_n_neg, batch_size=cross_batch_size, steps=cross_steps, lr=lr, tau=tau,
    dim=dim, K=K, ks=k_sweep, stride=stride, n_seg_frames=cross_seg_frames,
    segmentation_path=segmentation_path, seed=seed, seeds=cross_seeds, device=device, bf16=bf16)
display(Markdown("Training length per variant: " + "; ".join(
    f"{r}: {res.steps[r]} steps, " + ", ".join(f"{t} {s:.0f} s" for t, s in res.train_seconds[r].items())
    for r in res.rows if res.steps[r])))

# %% [markdown]
# ## Anchor accuracy R: ours beside the paper's
# Columns `X->Y`: trained on X, scored on Y's new drive (another world; mean over seeds); the last
# column is the mean over the six other-subset pairs. The paper's diagonal was of the same-drive kind
# (frames of the training drive), shown below the table.

# %%
rows, cols, acc = cross_scene.table(res, "accuracy")
prow, pcols, pacc = cross_scene.paper_table()
display(Markdown("**This run**\n\n" + cross_scene.markdown_table(rows, cols, acc)))
display(Markdown("**Paper (Table II)**\n\n" + cross_scene.markdown_table(prow, pcols, pacc)))
display(Markdown("**Same drive, other frames (the paper's diagonal kind)**: " + "; ".join(
    f"{r}: " + ", ".join(f"{t} {v['accuracy']:.4f}" for t, v in res.same_drive[r].items()) for r in rows)))
fig = plots.table_figure(acc, rows, cols, f"anchor accuracy R on new drives, mean over seeds {list(cross_seeds)}")
present.figure(fig, run_dir, "07_table_accuracy", "The table above as colours. Compare each training subset's "
               "own column (first of its three) with the other two: the off-diagonal cells are where background "
               "context helped in the paper.")

# %% [markdown]
# ## Which differences hold: bootstrap intervals over frames and seeds
# Each variant's mean over other-subset pairs, with a 95 % interval from resampling seeds and, within
# each seed, frames. An ordering is claimed only where two intervals do not overlap.

# %%
display(Markdown(cross_scene.ranking_text(res, "accuracy")))
display(Markdown(cross_scene.ranking_text(res, "ari")))

# %% [markdown]
# ## The same table in adjusted Rand index (anchors) and pixel mIoU (Hungarian)
# R counts agreeing pairs and is high even for poor clusterings; ARI is corrected for chance, and the
# pixel mIoU measures the segmentation itself against the masks.

# %%
_, _, ari = cross_scene.table(res, "ari")
_, _, miou = cross_scene.table(res, "miou")
display(Markdown("**ARI**\n\n" + cross_scene.markdown_table(rows, cols, ari)))
display(Markdown("**pixel mIoU**\n\n" + cross_scene.markdown_table(rows, cols, miou)))

# %% [markdown]
# ## Choice of K across scenes
# Mean anchor accuracy on the other subsets' **validation** drives against K, per variant (centres
# refitted per K); the test drives are not read here.

# %%
fig = plots.k_sweep_figure(res.ks, res.sweep, "mean cross-scene anchor accuracy (validation drives)",
                           "trained on one subset, scored on the others")
present.figure(fig, run_dir, "07_k_sweep", "Mean R on the other subsets against K, per variant: whether one "
               "variant's lead holds for every K or only at the K chosen.")

# %% [markdown]
# ## What the numbers show
# The text below is computed from the table and the intervals above.

# %%
text = cross_scene.summary(res)
display(Markdown(text))

# %%
mean = dict(zip(rows, acc[:, -1]))
write_metrics(run_dir, "07_cross_scene", dict(
    {f"mean_other_{r}": float(v) for r, v in mean.items()},
    steps_per_variant=int(cross_steps), train_seconds_total=float(sum(sum(d.values()) for d in res.train_seconds.values())),
    mean_other_ari={r: float(v) for r, v in zip(rows, ari[:, -1])},
    mean_other_miou={r: float(v) for r, v in zip(rows, miou[:, -1])},
    summary=text, ranking=cross_scene.ranking_text(res, "accuracy"), seeds=list(cross_seeds),
    intervals=res.intervals, result=res.to_json()));

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `cross_steps=240`: each variant trains four times as long; the paper's gaps between variants come from
#   full training, so watch whether ours widen or close.
# - `cross_variants=[base_DA, BG256]`: two variants only, about 2/5 of the time; the summary then
#   compares just those.
# - `cross_seeds=[0, 1, 2]`: a third seed per variant; the intervals narrow, and an ordering that
#   needs them to is not a finding yet.
