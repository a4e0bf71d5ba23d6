"""Benchmarks of the pipeline's speed and agreement (the ``bench`` command prints them).
Imports every stage before it.
"""
from .. import device as _device  # noqa: F401  (MKL VML set up on one thread first: device.warm_vml)
