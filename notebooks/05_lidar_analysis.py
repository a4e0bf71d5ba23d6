# %% [markdown]
# # 05 LiDAR analysis of the clusters (paper Fig. 9)
#
# Each LiDAR point is projected into the segmented image and takes the label of the pixel under it.
# Per cluster, box plots of the points' height above the local ground, averaged per 0.5 m cell, and
# of the height variance per cell show which clusters are flat road, rough ground or vegetation.
# The same statistics per **true** class (from the simulated point labels) sit beside them.

# %% tags=["parameters"]
run_dir = "runs/dev"
manifests = ["data/A/manifest.yaml"]
K = 6

# %%
import numpy as np

from offroadlib import plots
from offroadlib.colors import cluster_palette
from offroadlib.study import mapping_steps, pipeline, present, RunDir, write_metrics

main = pipeline.load_manifests(manifests)[0]
saved = pipeline.load_segmentations(RunDir(run_dir).segmentation)
frames = [main.frame(fid) for fid in saved if main.frame(fid).lidar]  # frames without a scan are skipped
present.note(f"{len(frames)} segmented frames have a LiDAR scan.")

# %% [markdown]
# ## Label transfer and height statistics
# Every point lands in exactly one bin (behind the camera, outside the image, on an unsegmented
# pixel, or labelled), so the counts add up to the number of points.

# %%
res = mapping_steps.lidar_heights(main, frames, [saved[f.id] for f in frames])
present.table({"points": res["counts"]}, index="", caption="Where each LiDAR point went")
present.table({"labelled points": res["point_scores"]}, index="",
              caption="Point clusters vs the points' true classes, after Hungarian matching (0-1)")

# %%
names = {c.id: c.name for c in main.classes or []}
if res["clusters"]:
    fig = plots.plot_height_figure(res["clusters"], cluster_palette(K), {i: f"cluster {i}" for i in range(K)},
                             truth=res["classes"] or None, truth_colors=main.class_colors(), truth_names=names)
    present.figure(fig, run_dir, "05_heights", "Height above local ground (mean per 0.5 m cell) and its variance, "
                   "per cluster (left) and per true class (right). A flat, low-variance cluster is road; tall "
                   "ones with high variance are bushes and trees; a cluster spanning both mixes terrain.")
else:
    present.note("No LiDAR scans on the segmented frames: nothing to analyse.")

# %%
medians = {i: float(np.median(s["cell_mean"])) for i, s in res["clusters"].items() if s["cell_mean"].size}
write_metrics(run_dir, "05_lidar_analysis", {
    "n_points_labelled": res["counts"].get("labelled", 0), "counts": res["counts"],
    "height_mean_spread": float(max(medians.values()) - min(medians.values())) if medians else 0.0,
    "cluster_median_height": medians, "point_accuracy": res["point_scores"]["accuracy"],
    "point_miou": res["point_scores"]["miou"]});

# %% [markdown]
# ## Try this
# Change one thing and rerun: `python -m offroadlib study --profile quick --resume --set KEY=VALUE`
# (`--resume` reruns only the notebooks the change reaches), or papermill `-p KEY VALUE` on this notebook.
#
# - `K=4`: fewer clusters; expect some box plots to span two true classes' heights.
# - `stride=3` (from notebook 04 on): finer label maps under the points; compare the point accuracy above.
# - On your own drive without LiDAR this notebook records zero labelled points and says so.
