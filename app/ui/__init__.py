"""Qt widgets and windows of DiffGI Studio."""
