"""Recordings, their MCAP format, importers, datasets, the simulator and the Detector contract."""
