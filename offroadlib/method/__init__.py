"""The method (paper III-B): patches, sampling, augmentation, the encoder, InfoNCE, training,
checkpoints, the paper's variants, anchor embedding, K-means centres. Imports data and core.
"""
