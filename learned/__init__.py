"""Learned detectors: torch models, KNN, training loop, checkpoints."""
