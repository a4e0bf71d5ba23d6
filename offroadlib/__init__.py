"""offroadlib: fine-grained off-road semantic segmentation and mapping via contrastive learning.

A reproducible implementation of Gao et al., IROS 2021. One small module per concept; see the
README for the study notebooks that use them.
"""
from .errors import OffroadError
from .data.manifest import Manifest, load_manifest, save_manifest

__version__ = "0.1.0"
__all__ = ["OffroadError", "Manifest", "load_manifest", "save_manifest", "__version__"]
