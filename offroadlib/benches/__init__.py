"""Benchmarks of the pipeline's speed and agreement (the ``bench`` command prints them).
Imports every stage before it.
"""
