"""Learning: window datasets, models and checkpoints, training plumbing, latent analysis, chunking."""
