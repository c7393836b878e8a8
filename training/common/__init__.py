"""Pieces every training script shares: configs, torch.distributed, checkpoints, EMA, batches, TensorBoard."""
