"""Headless data generation, training and evaluation scripts built on :mod:`diffgi`."""
