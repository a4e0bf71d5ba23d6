# Class grouping table: fine dataset classes -> traversability groups, so that K = 6 clusters can
# be scored against six groups. Names are matched case-insensitively after normalisation
# (runs of non-alphanumerics -> '_': 'Rock-Bed' == 'rock_bed'); a dataset class named
# 'a/b' (RUGD 'container/generic-object') matches when its full name or any '/'-part is listed.
# The synthetic world (offroadlib.data.synth) classes are listed too (stones count as obstacles).
# Override with your own file of the same form (python -m offroadlib import ... --groups FILE).
version: 1
ignore_id: 255            # grouped masks: id of ignored pixels (manifest ignore_ids)
ignore: [void, sky, unlabeled, unlabelled, background]
groups:
  - id: 0
    name: smooth_surface
    color: [128, 128, 128]
    classes: [asphalt, concrete, bridge, paved_road, road, pavement, smooth_trail]
  - id: 1
    name: loose_ground
    color: [140, 90, 40]
    classes: [dirt, sand, gravel, mulch, mud, rubble, dirt_road, gravel_road, soil, ground, hard_earth, soft_earth, rough_trail]
  - id: 2
    name: grass
    color: [0, 160, 0]
    classes: [grass, low_grass, high_grass, tall_grass, meadow, traversable_grass]
  - id: 3
    name: vegetation
    color: [0, 90, 40]
    classes: [tree, bush, shrub, vegetation, foliage, hedge, high_vegetation, non_traversable_low_vegetation]
  - id: 4
    name: obstacle
    color: [200, 30, 30]
    classes: [rock, rock_bed, stones, log, pole, fence, building, vehicle, object, container, generic_object,
              bicycle, person, sign, picnic_table, barrier]
  - id: 5
    name: water
    color: [0, 110, 255]
    classes: [water, puddle]
