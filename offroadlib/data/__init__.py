"""Data: manifests and their readers, dataset adapters, the synthetic world, the simulated
annotator, rigid transforms. Everything later stages read; imports only the core helpers.
"""
