"""Inference: segmenting frames with a trained encoder (the exact sliding window, the distilled
dense student) and run folders as segmenters. Imports method, data and core.
"""
