"""Garments: sewing patterns, their file formats and meshes."""
