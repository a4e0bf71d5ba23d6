"""Evaluation: anchor accuracy, ARI / NMI, Hungarian mIoU, the evaluation API, the baselines.
Imports inference, method, data and core.
"""
from .. import device as _device  # noqa: F401  (MKL VML set up on one thread first: device.warm_vml)
