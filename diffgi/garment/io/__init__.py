"""Sewing-pattern file formats."""
