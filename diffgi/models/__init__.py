"""Networks: the DiffGI-VAE (and, later, the flow-matching generators)."""
