# Recipe for the synthetic subset C (read by offroadlib.data.synth.generate_from_recipe and the study runner).
description: woodland paths (wet, leaf-covered) and flatland without road structure
subset: C
frames: 100
seed: 2
width: 640
height: 360
annotated_fraction: 0.1
test_fraction: 0.1
anchors_per_frame: 20
box_size: 32
beams: 32
azimuths: 1024
lidar: true
# Validation and test drives through other worlds of this subset (splits by place, not by frame):
# every choice reads the val drive, the test drive is scored once ("new_drive" in metrics.json).
drives:
  val: {seed: 1001, frames: 20}
  test: {seed: 2001, frames: 20}
