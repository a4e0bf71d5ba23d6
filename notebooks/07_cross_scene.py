# %% [markdown]
# # 07 Cross-scene validation (paper Table II)
#
# Each of the five variants is trained on each subset and scored on the held-out frames of all three
# subsets: `base` (no augmentation, no background), `base_DA` (augmentation), and `BG192/256/320`
# (augmentation plus a background window 3, 4 or 5 times the clip). The paper's claim is that the
# background context makes the features transfer better to other scenes. The two baselines
# (random-init encoder, hand-made features) go through the same clustering and scoring.
#
# Our data are not the paper's: three synthetic subsets with their own styles, smaller images and far
# shorter CPU training (see the training lengths below), so compare the *pattern* of the table, not
# the digits.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml", "data/B/manifest.yaml", "data/C/manifest.yaml"]
seed = 0
device = "auto"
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
    segmentation_path=segmentation_path, seed=seed, device=device)
display(Markdown("Training length per variant: " + "; ".join(
    f"{r}: {res.steps[r]} steps, " + ", ".join(f"{t} {s:.0f} s" for t, s in res.train_seconds[r].items())
    for r in res.rows if res.steps[r])))

# %% [markdown]
# ## Anchor accuracy R: ours beside the paper's
# Columns `X->Y`: trained on X, scored on Y's held-out frames; the last column is the mean over the
# six other-subset pairs.

# %%
rows, cols, acc = cross_scene.table(res, "accuracy")
prow, pcols, pacc = cross_scene.paper_table()
display(Markdown("**This run**\n\n" + cross_scene.markdown_table(rows, cols, acc)))
display(Markdown("**Paper (Table II)**\n\n" + cross_scene.markdown_table(prow, pcols, pacc)))
fig = plots.table_figure(acc, rows, cols, "anchor accuracy R, this run")
present.figure(fig, run_dir, "07_table_accuracy", "The table above as colours. Compare each training subset's "
               "own column (first of its three) with the other two: the off-diagonal cells are where background "
               "context helped in the paper.")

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
# Mean anchor accuracy on the other subsets against K, per variant (centres refitted per K).

# %%
fig = plots.k_sweep_figure(res.ks, res.sweep, "mean cross-scene anchor accuracy",
                           "trained on one subset, scored on the others")
present.figure(fig, run_dir, "07_k_sweep", "Mean R on the other subsets against K, per variant: whether one "
               "variant's lead holds for every K or only at the K chosen.")

# %% [markdown]
# ## What the numbers show
# The text below is computed from the table above.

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
    summary=text, result=res.to_json()));

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `cross_steps=400`: each variant trains twice as long; the paper's gaps between variants come from
#   full training, so watch whether ours widen or close.
# - `cross_variants=[base_DA, BG256]`: two variants only, about 2/5 of the time; the summary then
#   compares just those.
# - `seed=1`: other encoders and K-means; a difference between variants smaller than the change this
#   makes is not a finding.
