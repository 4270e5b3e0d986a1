"""Model-based detectors: dynamics, observers and threshold rules."""
