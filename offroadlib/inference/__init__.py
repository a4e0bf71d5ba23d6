"""Inference: segmenting frames with a trained encoder (the exact sliding window, the distilled
dense student) and run folders as segmenters. Imports method, data and core.
"""
from .. import device as _device  # noqa: F401  (MKL VML set up on one thread first: device.warm_vml)
