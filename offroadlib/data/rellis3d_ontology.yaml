# RELLIS-3D ontology (20 classes incl. void): id, name, colour (RGB).
# Source: unmannedlab/RELLIS-3D, benchmarks/SalsaNext/train/tasks/semantic/config/labels/rellis.yaml
# (its comment says "bgr" but the values equal RUGD's RGB colours; see
# ../shared/data/rellis3d_example/PROVENANCE.md). Ids are those of the label masks and .label files.
classes:
  - {id: 0, name: void, color: [0, 0, 0]}
  - {id: 1, name: dirt, color: [108, 64, 20]}
  - {id: 3, name: grass, color: [0, 102, 0]}
  - {id: 4, name: tree, color: [0, 255, 0]}
  - {id: 5, name: pole, color: [0, 153, 153]}
  - {id: 6, name: water, color: [0, 128, 255]}
  - {id: 7, name: sky, color: [0, 0, 255]}
  - {id: 8, name: vehicle, color: [255, 255, 0]}
  - {id: 9, name: object, color: [255, 0, 127]}
  - {id: 10, name: asphalt, color: [64, 64, 64]}
  - {id: 12, name: building, color: [255, 0, 0]}
  - {id: 15, name: log, color: [102, 0, 0]}
  - {id: 17, name: person, color: [204, 153, 255]}
  - {id: 18, name: fence, color: [102, 0, 204]}
  - {id: 19, name: bush, color: [255, 153, 204]}
  - {id: 23, name: concrete, color: [170, 170, 170]}
  - {id: 27, name: barrier, color: [41, 121, 255]}
  - {id: 31, name: puddle, color: [134, 255, 239]}
  - {id: 33, name: mud, color: [99, 66, 34]}
  - {id: 34, name: rubble, color: [110, 22, 138]}
ignore: [void, sky]
