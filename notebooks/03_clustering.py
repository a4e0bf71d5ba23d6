# %% [markdown]
# # 03 Clustering and anchor accuracy
#
# Every training anchor is encoded and K-means (on the training anchors only) gives K centres. A
# patch takes the label of its most similar centre. The **anchor accuracy** R (paper III-D) of a
# frame is the Rand index of the clusters against the frame's anchor labels; ARI and NMI are its
# chance-corrected relatives. Frames are held out **by place**:
#
# - `new_drive`: test frames of a drive through another world, never seen in training (the honest score);
# - `same_drive`: held-out frames of the training drive, 1-2 m from a training frame (the paper's kind
#   of score: near-duplicates, kept for comparison);
# - `val`: a third drive, read by every choice (here the K sweep); test frames are read once.
#
# Each number is the mean over the training seeds of notebook 02, with its standard deviation.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml", "data/B/manifest.yaml", "data/C/manifest.yaml"]
seed = 0
seeds = [0, 1, 2]
K = 6
k_sweep = [2, 3, 4, 5, 6, 7, 8, 9, 10]
recipe = ""
recipe_ablation = {}

# %%
import numpy as np

from offroadlib import plots
from offroadlib.study import pipeline, present, seeds as seed_runs, write_metrics

subsets = pipeline.load_manifests(manifests)
names = [pipeline.subset_name(m) for m in subsets]
models = seed_runs.load_seed_models(run_dir, seeds)

# %% [markdown]
# ## K-means and anchor scores, per seed
# Centres of each seed's model are fitted on the training anchors of the first subset; the other
# subsets are scored with the same centres (cross-scene). The random-init encoder is the floor; the
# hand-made Lab colour + LBP texture features (fitted on the same training anchors) are the classic baseline.

# %%
res = seed_runs.score_seeds(models, subsets[0], subsets, K, seed, ks=k_sweep, run_dir=run_dir)
S, rnd, hand = res["subsets"], res["random_init"], res["handcrafted"]
present.table({f"{n}, {es}": {"R": S[n][es]["accuracy"]["mean"], "R sd": S[n][es]["accuracy"]["std"],
                              "ARI": S[n][es]["ari"]["mean"], "ARI sd": S[n][es]["ari"]["std"],
                              "NMI": S[n][es]["nmi"]["mean"], "random-init R": rnd[n][es]["accuracy"],
                              "hand-made R": hand[n][es]["accuracy"],
                              "frames": res["per_seed"][seeds[0]][n][es]["n_frames"]}
               for n in names for es in seed_runs.EVAL_SETS}, index="subset, frames",
              caption=f"Anchor scores, K = {K}: mean and sd over training seeds {list(seeds)}. new_drive: another "
                      "world (the honest held-out score); same_drive: frames of the training drive (near-duplicates, "
                      "the paper's kind); val: the drive choices read.")

# %% [markdown]
# ## Choice of K (paper Fig. 7), on validation drives only
# Mean anchor accuracy on the validation drives against the number of clusters (mean over seeds).
# The paper finds the score stable for K >= 4 and uses K = 6.

# %%
fig = plots.k_sweep_figure(k_sweep, res["sweep"], title="anchor accuracy on validation drives vs K")
present.figure(fig, run_dir, "03_k_sweep", "Validation anchor accuracy R against K, per subset (mean over seeds; "
               "test drives are not read here). R rewards pairs kept apart, so it rises with K until clusters split "
               f"one terrain (the paper: stable from K = 4). Best K on {names[0]}'s validation drive: "
               f"{res['k_best_val']}; the study uses K = {K}.")

# %% [markdown]
# ## The recipe with one part changed (same seeds)
# When notebook 02 also trained every seed with `recipe_ablation` changed (empty by default; the README's real
# profile run set the previous recipe), both are clustered and scored the same way: validation first (the split
# every choice reads), then the test groups. A difference counts only where it is larger than the spread over
# seeds.

# %%
ablation = {}
if recipe and recipe_ablation:
    ab = seed_runs.score_seeds(seed_runs.load_seed_models(f"{run_dir}/ablation", seeds), subsets[0], subsets, K, seed)
    ablation = {"overrides": dict(recipe_ablation), "subsets": {n: ab["subsets"][n] for n in names}}
    present.table({f"{n}, {es}": {"ARI": S[n][es]["ari"]["mean"], "ARI sd": S[n][es]["ari"]["std"],
                                  "ARI changed": ab["subsets"][n][es]["ari"]["mean"],
                                  "ARI changed sd": ab["subsets"][n][es]["ari"]["std"],
                                  "R": S[n][es]["accuracy"]["mean"], "R changed": ab["subsets"][n][es]["accuracy"]["mean"]}
                   for n in names for es in ("val", "new_drive")}, index="subset, frames",
                  caption=f"The '{recipe}' recipe as trained, and 'changed': the same seeds {list(seeds)} trained "
                          f"with {recipe_ablation}; mean and sd over seeds, K = {K}.")
else:
    present.note("No ablation was trained (notebook 02's `recipe_ablation` is empty).")

# %%
mean = lambda n, es, k="accuracy": S[n][es][k]["mean"]  # noqa: E731
write_metrics(run_dir, "03_clustering", {
    "K": K, "seeds": list(seeds), "k_best_val": res["k_best_val"],
    "anchor_accuracy_train": S["train"]["train"]["accuracy"]["mean"],
    "anchor_accuracy_test": mean(names[0], "new_drive"), "anchor_accuracy_same_drive": mean(names[0], "same_drive"),
    "anchor_accuracy_other": float(np.mean([mean(n, "new_drive") for n in names[1:]])) if names[1:] else float("nan"),
    "subsets": {n: S[n] for n in names}, "train": S["train"]["train"], "random_init": {n: rnd[n] for n in names},
    "handcrafted": {n: hand[n] for n in names},
    "new_drive_world_seeds": {n: seed_runs.world_seeds(m) for n, m in zip(names, subsets)},
    "val_world_seeds": {n: seed_runs.world_seeds(m, "val") for n, m in zip(names, subsets)},
    "k_sweep": {"ks": list(k_sweep), "split": "val", **res["sweep"]}, **({"ablation": ablation} if ablation else {})});

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `K=4`: coarser clusters; R on held-out frames usually changes little (see the K sweep above), while
#   notebook 04's mIoU can drop when two classes share a cluster.
# - `K=10`: finer clusters split terrain the anchors call one label, so R and ARI on held-out frames fall.
# - `seeds=[0]`: one training seed; the table then has no spread, and no difference in it can be told
#   from seed noise.
