"""The synthetic off-road world: terrain classes with distinct texture and geometry, a camera and a
spinning LiDAR ray-cast against it, a vehicle drive, simulated anchors, and a manifest.

Entry points: :func:`generate` (one drive), :func:`generate_drives` (training, validation and test
drives) and :func:`generate_from_recipe` (``data_manifests/synthetic_*.yaml``);
``python -m offroadlib synth --subset A --frames 100 --seed 0 --out DIR``.
"""
from .drives import generate_drives, generate_from_recipe
from .generate import generate
from .styles import CLASSES, SKY_ID, STYLES

__all__ = ["generate", "generate_drives", "generate_from_recipe", "CLASSES", "SKY_ID", "STYLES"]
