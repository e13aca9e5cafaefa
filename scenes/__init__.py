"""Scenes: trimesh-built worlds described in TOML scene files."""
