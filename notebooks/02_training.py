# %% [markdown]
# # 02 Training the patch encoder
#
# The encoder (AlexNet-style, 6-channel input for foreground + background) is trained with InfoNCE:
# the query must be closer to its positive than to every negative (paper eq. 1). Training uses only
# the training frames of the first subset. One encoder is trained per seed of `seeds` (the same data,
# another initialisation and sampling): every headline number of the study is a mean over them, with
# its spread. The first seed's model is `run_dir/model/`, the others `run_dir/models/seed<s>/`.
#
# With `recipe` set (the real profile: `recipe = "real"`) each seed instead runs the recipe of that
# profile, exactly what `python -m offroadlib train --profile real` runs: self-supervised pretraining
# on every training frame, labelled or not (when `pretrain_steps` > 0), the anchor InfoNCE, then a
# whole-frame network on the same anchors (`frame_steps`; `offroadlib.method.frame_net`), saved inside
# the model: an anchor's or a pixel's embedding is then the window's and the frame's side by side
# (`recipe_overrides` changes the recipe's values, as `train --set` does); `variant` and the sizes
# below are then not used.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml"]
seeds = [0, 1, 2]
device = "auto"
bf16 = "off"
variant = "BG256"
fg_size_1920 = 96
input_size = 64
n_neg = 16
batch_size = 32
steps = 100
lr = 0.001
tau = 0.07
dim = 128
recipe = ""
recipe_overrides = {}
recipe_ablation = {}

# %%
import numpy as np

from offroadlib import plots
from offroadlib.study import pipeline, present, seeds as seed_runs, write_metrics

main = pipeline.load_manifests(manifests)[0]
hyper = dict(fg_size_1920=fg_size_1920, input_size=input_size, n_neg=n_neg, batch_size=batch_size, steps=steps,
             lr=lr, tau=tau, dim=dim, device=device, bf16=bf16)
if recipe:
    from offroadlib.method.recipe import recipe_from_profile

    rec = recipe_from_profile(recipe, {**recipe_overrides, "seed": seeds[0]})
    cfg, n_neg = rec.train_config(main.calibration.width), rec.n_neg
    present.settings(rec.pretrain_config(), f"Pretraining of the '{recipe}' recipe ({rec.pretrain_steps} steps "
                     "on every training frame, labelled or not)")
    if rec.frame_config() is not None:
        present.settings(rec.frame_config(), f"The '{recipe}' recipe's whole-frame network (trained on the anchors)")
else:
    cfg = pipeline.train_config(variant, main.calibration.width, seed=seeds[0], **hyper)
present.settings(cfg, "Training configuration (sizes in pixels of the source frames)")

# %% [markdown]
# ## Train, once per seed
# Each model, a checkpoint per epoch, the loss log and the config go to its folder.

# %%
results = seed_runs.train_seeds(main, seeds, run_dir, variant, recipe=recipe, recipe_overrides=recipe_overrides, **hyper)
result = results[seeds[0]]
present.note(f"Trained {len(results)} seeds ({', '.join(str(s) for s in results)}), "
             + (f"windows {len(result.history)} steps each, " if result.history else
                "no window (the frame network alone is the embedding), ")
             + f"in {sum(seed_runs.train_seconds(r) for r in results.values()):.1f} s on {result.log['device']}, from "
             f"{result.log['n_anchors']} anchors on {result.log['n_frames']} training frames."
             + (f" Their whole-frame networks: {result.log['frame_net']['steps']} steps each, "
                f"{sum(r.log['frame_net']['seconds'] for r in results.values()):.1f} s in all."
                if result.log.get("frame_net") else ""))

# %% [markdown]
# ## The same seeds with one part of the recipe changed
# With `recipe_ablation` set (empty by default; e.g. `{frame_backbone: scratch, frame_weight: 0.5}`, the previous
# recipe: the scratch network beside the windows; `{frame_steps: 0}`, the windows alone; `{pretrain_steps: 300}`,
# the self-supervised pretraining, for a recipe whose windows are trained), every seed is trained a second time
# with those recipe values changed, into `run_dir/ablation/`; notebook 03 scores both on the validation and then
# the test frames, so the part's worth is measured on the same seeds.

# %%
if recipe and recipe_ablation:
    ablated = seed_runs.train_seeds(main, seeds, f"{run_dir}/ablation", variant, recipe=recipe,
                                    recipe_overrides={**recipe_overrides, **recipe_ablation})
    present.note(f"Trained {len(ablated)} seeds with {recipe_ablation} in "
                 f"{sum(seed_runs.train_seconds(r) for r in ablated.values()):.1f} s.")
else:
    present.note("No ablation asked for (`recipe_ablation` is empty, or no recipe is trained).")

# %% [markdown]
# ## Loss curve
# log(1 + n) is the loss of an encoder that cannot tell the positive from the n negatives (all
# similarities equal); training must bring the loss below it. When the frame network alone is the
# embedding (`frame_weight: 1`), the curve is that network's (a supervised contrastive loss over the
# anchors' points within each frame), as the windows are not trained.

# %%
curves, kind = seed_runs.loss_curves(results)
loss = np.array(curves[seeds[0]])
fig = plots.loss_figure({f"{recipe or variant} seed {s}": c for s, c in curves.items()})
present.figure(fig, run_dir, "02_loss", (f"InfoNCE loss per step. Chance level log(1 + n) = {np.log(1 + n_neg):.3f}"
               if kind == "windows" else "The whole-frame network's loss per step") + "; the mean of the last 10 % of "
               f"steps is {loss[-max(1, len(loss) // 10):].mean():.3f}. A curve still falling at the end means more "
               "steps would help.")

# %% [markdown]
# ## Similarity of a query anchor to the other anchors (paper Fig. 6)
# On a validation frame (another drive), each anchor box is filled with its cosine similarity to the
# query (white outline). A trained encoder makes anchors of the query's label red and the others blue.

# %%
sim = pipeline.anchor_similarity(result.model, main, cfg, split="val" if main.frames_with_anchors("val") else "train")
fig = plots.similarity_figure(sim["image"], sim["boxes"], sim["sims"], sim["query"],
                              f"frame {sim['frame']}: similarity to the query")
present.figure(fig, run_dir, "02_similarity", f"Cosine similarity of every anchor to the query (white outline) on "
               f"a {sim['split']} frame: mean {sim['same_mean']:.3f} for anchors of the query's label, "
               f"{sim['diff_mean']:.3f} for the others. Red boxes of another label are the encoder's confusions.")

# %%
tail = max(1, len(loss) // 10)
write_metrics(run_dir, "02_training", {
    "first_loss": float(loss[:tail].mean()), "final_loss": float(loss[-tail:].mean()), "steps": len(loss),
    "train_seconds": float(sum(seed_runs.train_seconds(r) for r in results.values())), "query_pos_sim": sim["same_mean"],
    "query_neg_sim": sim["diff_mean"], "chance_loss": float(np.log(1 + n_neg)),
    "variant": f"recipe {recipe}" if recipe else variant,
    "seeds": list(seeds), "similarity_split": sim["split"],
    "final_loss_per_seed": {str(s): float(np.mean(c[-max(1, len(c) // 10):])) for s, c in curves.items()},
    "train_seconds_per_seed": {str(s): seed_runs.train_seconds(r) for s, r in results.items()}, "loss_of": kind});

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `steps=100`: a quarter of the quick profile's training; expect a higher final loss and a lower
#   held-out anchor accuracy in notebook 03 (the cosine schedule then decays four times faster).
# - `n_neg=4`: an easier task; the chance level falls to log 5 = 1.61 and the loss with it, which
#   says nothing about better features: compare notebook 03's scores instead.
# - `variant=base`: no background context and no augmentation (3-channel input). In the paper the
#   variants differ little on their own subset (R 0.969-0.999) and more on the others: see notebook 07.
# - `seeds=[0, 1, 2, 3, 4]`: more training seeds; the spread between seeds is the yardstick for every
#   difference this study reports.
