"""Photogrammetry ingest, circle fits, frames, pose series with uncertainty, campaign HDF5."""
