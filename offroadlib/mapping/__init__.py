"""Mapping: camera and LiDAR geometry, label transfer to points, BEV semantic maps and their
files. Imports evaluation and earlier stages.
"""
