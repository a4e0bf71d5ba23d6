# %% [markdown]
# # 03 Clustering and anchor accuracy
#
# Every training anchor is encoded and K-means (on the training anchors only) gives K centres. A
# patch takes the label of its most similar centre. The **anchor accuracy** R (paper III-D) of a
# frame is the Rand index of the clusters against the frame's anchor labels; we report its mean over
# held-out frames of the same subset and of the other subsets (cross-scene).

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml", "data/B/manifest.yaml", "data/C/manifest.yaml"]
seed = 0
K = 6
k_sweep = [2, 3, 4, 5, 6, 7, 8, 9, 10]

# %%
import numpy as np

from offroadlib import plots
from offroadlib.checkpoint import load_model
from offroadlib.cluster import save_centres
from offroadlib.study import pipeline, present, RunDir, write_metrics

subsets = pipeline.load_manifests(manifests)
names = [pipeline.subset_name(m) for m in subsets]
model, cfg = load_model(RunDir(run_dir).model)

# %% [markdown]
# ## K-means and anchor scores
# Scores on the training anchors (fit quality), on held-out frames of the training subset, and on
# held-out frames of the other subsets. ARI and NMI are the chance-corrected relatives of R.

# %%
res = pipeline.fit_and_score(model, cfg, subsets[0], subsets, K, seed, ks=k_sweep)
save_centres(RunDir(run_dir).centres, res["centres"], {"K": K, "seed": seed})
present.table({("training anchors" if n == "train" else f"held-out, {n}" + (" (same drive)" if n == names[0] else " (new drive)")):
               {"R": res[n]["accuracy"], "ARI": res[n]["ari"], "NMI": res[n]["nmi"], "frames": res[n]["n_frames"]}
               for n in ["train"] + names}, index="anchors scored", caption=f"Anchor scores, K = {K}")

# %% [markdown]
# ## Choice of K (paper Fig. 7)
# Mean anchor accuracy on held-out frames against the number of clusters. The paper finds the score
# stable for K >= 4 and uses K = 6.

# %%
fig = plots.k_sweep_figure(k_sweep, res["sweep"], title="anchor accuracy on held-out frames vs K")
present.figure(fig, run_dir, "03_k_sweep", "Held-out anchor accuracy R against K, per subset. R rewards pairs "
               "kept apart, so it rises with K until clusters split one terrain; a flat stretch means K is not "
               "critical there (the paper: stable from K = 4).")

# %%
other = [res[n]["accuracy"] for n in names[1:]]
write_metrics(run_dir, "03_clustering", {
    "K": K, "anchor_accuracy_train": res["train"]["accuracy"], "anchor_accuracy_test": res[names[0]]["accuracy"],
    "anchor_accuracy_other": float(np.mean(other)) if other else float("nan"),
    "scores": {n: {k: res[n][k] for k in ("accuracy", "ari", "nmi")} for n in ["train"] + names},
    "k_sweep": {"ks": list(k_sweep), **res["sweep"]}});

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `K=4`: coarser clusters; R on held-out frames usually changes little (see the K sweep above), while
#   notebook 04's mIoU can drop when two classes share a cluster.
# - `K=10`: finer clusters split terrain the anchors call one label, so R and ARI on held-out frames fall.
# - `seed=1`: another K-means initialisation (and, from notebook 02 on, another encoder); compare the
#   change with the differences between subsets in the table above.
