# %% [markdown]
# # 08 Real frames: RUGD and RELLIS-3D
#
# The synthetic world is a stand-in; this notebook runs the method on real off-road frames, if the
# sample folder (`real_data_dir`, by default `../shared/data`) is present. RUGD and RELLIS masks are
# mapped to shared class groups, anchors are simulated on the grouped masks (as an annotator would
# click them), and an encoder is trained on the RUGD training sequences. We score it on **other**
# RUGD sequences and on the RELLIS frame, beside the study's main model (notebook 02, trained on the
# first manifest: the synthetic subset, or YCOR in the real profile) and the two baselines, all
# clustered on the same RUGD training anchors. When the main model was trained on real frames (the
# real profile), the RUGD encoder is also scored on that dataset's test frames: the cross-dataset
# part of the study, trained on one real dataset and tested on the other, both ways. With `recipe`
# set, the RUGD encoder is trained by that recipe (pretraining included), as notebook 02's was.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml"]
seed = 0
device = "auto"
bf16 = "off"
variant = "BG256"
fg_size_1920 = 96
input_size = 64
n_neg = 16
batch_size = 32
real_steps = 150
lr = 0.001
tau = 0.07
dim = 128
K = 6
segmentation_path = "fast"
real_data_dir = "../shared/data"
real_test_sequences = ["trail-6", "trail-9", "village", "park-2"]
real_stride_1920 = 24
recipe = ""
recipe_overrides = {}

# %%
import numpy as np
from IPython.display import Markdown, display

from offroadlib import plots
from offroadlib.colors import cluster_palette, colorize
from offroadlib.method.checkpoint import load_model
from offroadlib.study import pipeline, present, real_data, seeds as seed_runs, RunDir, write_metrics

have = real_data.available(real_data_dir)
present.note("Real sample folders: " + ", ".join(f"{k} {'found' if v else 'absent'}" for k, v in have.items())
             + f" (under `{real_data_dir}`).")

# %% [markdown]
# ## Import, group, simulate anchors
# (Skipped, and recorded in the metrics, when the folder is absent.)

# %%
ms = real_data.prepare_real(real_data_dir, RunDir(run_dir).real, real_test_sequences, seed=seed) if have["rugd"] else {}
if ms:
    present.table({name: next(iter(pipeline.annotation_summary([m]).values())) for name, m in ms.items()},
                  index="dataset", digits=1, caption="Frames and simulated anchors per dataset")

# %% [markdown]
# ## Train on the RUGD training sequences

# %%
if ms:
    from offroadlib.method.train import train

    rugd = ms["rugd"]
    if recipe:
        from offroadlib.method.recipe import recipe_from_profile, train_recipe

        run = train_recipe(rugd, recipe_from_profile(recipe, {**recipe_overrides, "seed": seed}), RunDir(run_dir).real)
        result, cfg = run["result"], run["config"]
    else:
        cfg = pipeline.train_config(variant, rugd.calibration.width, fg_size_1920, input_size, n_neg, batch_size,
                                    real_steps, lr, tau, dim, seed, device, bf16=bf16)
        result = train(rugd, cfg, RunDir(run_dir).real / "model", progress=False)
    curves, kind = seed_runs.loss_curves({seed: result})  # the frame network's when it alone is the embedding
    fig = plots.loss_figure({"RUGD": curves[seed]})
    present.figure(fig, None, None, f"Loss of the RUGD {'encoder' if kind == 'windows' else 'whole-frame network'}: "
                   f"{len(curves[seed])} steps in {seed_runs.train_seconds(result):.0f} s. A curve still falling means "
                   "the real-data model is under-trained.")
else:
    display(Markdown(f"**No real data found under `{real_data_dir}`: this notebook records that and stops here.**"))

# %% [markdown]
# ## Scores on held-out sequences and on RELLIS
# K-means on the RUGD training anchors for every model; R, ARI, NMI on the held-out anchors; mIoU
# and accuracy of the segmented frames after one Hungarian matching per model and set.

# %%
scores = {}
if ms:
    main_model, main_cfg = load_model(RunDir(run_dir).model)
    main = pipeline.load_manifests(manifests)[0]
    main_name = real_data.main_name(main)
    fns = real_data.embed_fns(result.model, cfg, main_model, main_cfg, main.calibration.width, rugd.calibration.width,
                              K, rugd, seed, main_name=main_name)
    evals = {"rugd_test": (rugd, "test")}
    if "rellis" in ms:
        evals["rellis"] = (ms["rellis"], None)
    if main.dataset != "synthetic" and main.frames_with_anchors("test"):  # the other way: RUGD-trained on it
        evals[f"{main_name.removesuffix('_trained')}_test"] = (main, "test")
    scores = real_data.score_real(fns, rugd, evals, K, seed, real_stride_1920, segmentation_path)
    rows = list(scores)
    cols = [f"{e} {k}" for e in evals for k in ("accuracy", "ari", "nmi", "miou")]
    vals = np.array([[scores[r][e][k] for e in evals for k in ("accuracy", "ari", "nmi", "miou")] for r in rows])
    present.table({r: dict(zip(cols, row)) for r, row in zip(rows, vals)}, index="model",
                  caption="Real frames: anchor R / ARI / NMI and pixel mIoU (0-1)")
    fig = plots.table_figure(vals, rows, cols, "real frames: anchor and pixel scores")
    present.figure(fig, run_dir, "08_real_scores", "The table as colours. The question is the first row against "
                   "the last two: does training on a few real frames beat features that were never trained?")

# %% [markdown]
# ## Segmentations of held-out real frames

# %%
if ms:
    e = "rugd_test"
    frames = scores["rugd_trained"][e]["frames"][:3]
    pal, gt_pal = cluster_palette(K), rugd.class_colors()
    rows_img = [[rugd.load_image(f)] + [colorize(scores[mo][e]["segs"][i].labels, pal) for mo in scores]
                + [gt_pal[rugd.load_mask(f)]] for i, f in enumerate(frames)]
    fig = plots.segmentation_figure(rows_img, ["image"] + list(scores) + ["grouped truth"], [f.id for f in frames])
    present.figure(fig, run_dir, "08_real_segmentations", "Held-out RUGD frames segmented by each model, beside "
                   "the truth mapped to class groups: look for which model's regions follow the trail's edges.")

# %%
write_metrics(run_dir, "08_real_data", dict(
    available=int(bool(ms)), rugd=int(have["rugd"]), rellis=int(have["rellis"]),
    **real_data.flat_scores(scores)));

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `real_steps=40`: a fifth of the quick profile's RUGD training; compare the RUGD and RELLIS rows
#   (this project once measured RELLIS mIoU 0.354 at 60 steps against 0.172 at 300: one frame decides).
# - `real_test_sequences=[trail-9]`: more RUGD sequences train, fewer test; the held-out scores rest
#   on fewer frames.
# - `real_stride_1920=48`: coarser segmentation of real frames, four times fewer windows.
