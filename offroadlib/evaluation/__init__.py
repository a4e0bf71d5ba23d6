"""Evaluation: anchor accuracy, ARI / NMI, Hungarian mIoU, the evaluation API, the baselines.
Imports inference, method, data and core.
"""
