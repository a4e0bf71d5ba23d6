"""The method (paper III-B): patches, sampling, augmentation, the encoder, InfoNCE, training,
checkpoints, the paper's variants, anchor embedding, K-means centres. Imports data and core.
"""
from .. import device as _device  # noqa: F401  (MKL VML set up on one thread first: device.warm_vml)
