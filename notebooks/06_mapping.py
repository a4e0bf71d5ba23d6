# %% [markdown]
# # 06 Mapping: a bird's-eye-view semantic map of the drive
#
# Every frame of the drive is segmented and its labels are projected onto a horizontal grid (paper
# III-E), either through the **flat-ground** assumption (pixel rays meet z = 0 in the vehicle frame)
# or **through LiDAR points** (terrain-aware). Poses add the frames into one world map. Each cell
# counts votes per cluster; its label is the argmax and its confidence max / sum of the votes.
# The synthetic world has a ground-truth class map, so after a Hungarian matching of clusters to
# classes we can measure the map's accuracy, and whether confidence separates right from wrong cells.
# The drive mapped is the subset's **test drive** (another world, never trained on) when there is one.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml"]
seeds = [0, 1, 2]
K = 6
stride = 6
segmentation_path = "fast"
map_cell_m = 0.5
map_size_m = 60.0

# %%
import numpy as np

from offroadlib.evaluation import evaluate
from offroadlib import plots
from offroadlib.evaluation.intervals import seed_summary
from offroadlib.colors import cluster_palette, colorize
from offroadlib.method.checkpoint import load_model
from offroadlib.method.cluster import load_centres
from offroadlib.study import mapping_steps, pipeline, present, seeds as seed_runs, RunDir, write_metrics

main, drive_note = mapping_steps.mapping_manifest(pipeline.load_manifests(manifests)[0])
present.note(drive_note)
model, cfg = load_model(RunDir(run_dir).model)
centres, _ = load_centres(RunDir(run_dir).centres)
frames, poses, note = mapping_steps.mapping_frames(main)  # frames with a vehicle pose
present.note(note)
student = pipeline.run_student(run_dir) if segmentation_path == "fast" else None  # distilled in 04, if any
segs = evaluate.segment_frames(evaluate.encoder_embed_fn(model, cfg), main, frames, centres, stride, segmentation_path,
                               student=student)
present.note(f"{len(frames)} frames segmented in {sum(s.seconds for s in segs):.1f} s by the "
             f"{'distilled student' if student is not None else segmentation_path + ' path'}.")

# %% [markdown]
# ## Accumulate the maps

# %%
maps = mapping_steps.build_maps(main, frames, segs, K, map_cell_m, map_size_m, poses=poses)
present.table({mode: maps["counts"][mode] for mode in ("flat", "lidar") if maps["counts"][mode]}, index="projection",
              caption="Votes: pixels (flat ground) or LiDAR points, and where they went")

# %% [markdown]
# ## Maps, confidence and the ground truth
# Cluster colours in the maps (white: no votes); confidence from 1/K (split votes) to 1 (unanimous).

# %%
pal, white = cluster_palette(K), (255, 255, 255)
truth = (mapping_steps.truth_map_crop(main, maps["flat"].grid) if main.ground_truth_map is not None
         else np.full(maps["flat"].grid.shape, -1))
voted = {mode: maps[mode].label_map() >= 0 for mode in ("flat", "lidar")}
fig = plots.maps_figure([("flat-ground map", colorize(maps["flat"].label_map(), pal, white)),
                         ("LiDAR map", colorize(maps["lidar"].label_map(), pal, white)),
                         ("ground-truth classes", colorize(truth, main.class_colors(), white)),
                         ("confidence, flat", np.where(voted["flat"], maps["flat"].confidence(), np.nan)),
                         ("confidence, LiDAR", np.where(voted["lidar"], maps["lidar"].confidence(), np.nan))], cols=3)
present.figure(fig, run_dir, "06_maps", "Top-down maps of the whole test drive. Compare the shapes of the road and "
               "the verges with the truth, and look where confidence drops: at class borders, and in cells few "
               "frames voted for.")

# %% [markdown]
# ## Map accuracy against the ground-truth class map
# Clusters are matched to classes once per map (Hungarian), then every voted cell is right or wrong.
# If confidence means something, right cells have higher mean confidence than wrong ones.

# %%
scores = mapping_steps.map_scores(maps, main)  # NaN without a ground-truth map
present.table({mode: {"cell accuracy": s["accuracy"], "voted cells": s["n_cells"], "confidence, right cells":
                      s["conf_right"], "confidence, wrong cells": s["conf_wrong"]} for mode, s in scores.items()},
              index="projection", caption=f"Map vs the ground-truth class map ({map_cell_m} m cells)")

# %% [markdown]
# ## Confidence seen from the camera (paper Fig. 10f)
# Each pixel's ground point looks up its cell in the final LiDAR map (the flat map without LiDAR).

# %%
i = len(frames) // 2
mode = "lidar" if maps["counts"]["lidar"] else "flat"
conf, known = maps[mode].confidence_in_camera(main.calibration, poses[i])
f = frames[i]
fig = plots.overlay_figure(main.load_image(f), np.where(known, conf, np.nan), f"frame {f.id}: map confidence")
present.figure(fig, run_dir, "06_confidence_camera", "The final map's confidence seen from one camera pose. Look "
               "for where it drops: near class borders, and in the far range that few frames saw.")

# %% [markdown]
# ## Map accuracy over training seeds
# Every seed's model and centres map the same drive (batched exact path, the same for every seed).

# %%
per_seed = {}
cents = seed_runs.load_seed_centres(run_dir, seeds)
for s, (mdl, c) in seed_runs.load_seed_models(run_dir, seeds).items():  # one map per trained model
    sg = evaluate.segment_frames(evaluate.encoder_embed_fn(mdl, c), main, frames, cents[s], stride, "fast")
    per_seed[s] = mapping_steps.map_scores(mapping_steps.build_maps(main, frames, sg, K, map_cell_m, map_size_m,
                                                                    poses=poses, keep_points=False), main)
map_seeds = {mode: {k: seed_summary([per_seed[s][mode][k] for s in per_seed]) for k in ("accuracy", "conf_right", "conf_wrong")}
             for mode in ("flat", "lidar")}
present.table({mode: {"cell accuracy": d["accuracy"]["mean"], "sd": d["accuracy"]["std"],
                      "confidence, right": d["conf_right"]["mean"], "confidence, wrong": d["conf_wrong"]["mean"]}
               for mode, d in map_seeds.items()}, index="projection",
              caption=f"Map accuracy over training seeds {list(per_seed)}: mean and sd")

# %%
out = RunDir(run_dir).map
paths = {mode: maps[mode].save(out, pal, prefix=f"bev_{mode}") for mode in ("flat", "lidar")}
if maps["counts"]["lidar"]:
    ply = maps["lidar"].to_ply(out / "bev_lidar_points.ply", pal)
present.note("Map files in the run folder's `map/`: " + ", ".join(f"`{p.name}`" for p in sorted(out.iterdir())))
write_metrics(run_dir, "06_mapping", {
    "map_accuracy_flat": scores["flat"]["accuracy"], "map_accuracy_lidar": scores["lidar"]["accuracy"],
    "conf_right_flat": scores["flat"]["conf_right"], "conf_wrong_flat": scores["flat"]["conf_wrong"],
    "conf_right_lidar": scores["lidar"]["conf_right"], "conf_wrong_lidar": scores["lidar"]["conf_wrong"],
    "n_cells_flat": scores["flat"]["n_cells"], "n_cells_lidar": scores["lidar"]["n_cells"],
    "counts": maps["counts"], "n_frames": len(frames), "drive": frames[0].sequence if frames else None,
    "seeds": list(seeds), "over_seeds": map_seeds, "map_accuracy_lidar_mean": map_seeds["lidar"]["accuracy"]["mean"],
    "map_accuracy_flat_mean": map_seeds["flat"]["accuracy"]["mean"]});

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `map_cell_m=0.25`: cells a quarter of the area; sharper borders, fewer votes per cell, so lower
#   confidence and a noisier accuracy.
# - `map_size_m=30`: only the middle of the drive is mapped; fewer, better-observed cells.
# - `segmentation_path=exact` (from notebook 04 on): the paper's path for every frame; slower, and
#   the map shows whether the student's disagreement with it matters after voting.
