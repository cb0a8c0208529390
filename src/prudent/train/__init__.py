"""The training loop, run directories, logging and checkpoints."""
