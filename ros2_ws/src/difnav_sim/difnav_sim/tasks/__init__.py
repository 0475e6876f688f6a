"""VLN-CE tasks: R2R-CE episodes, instruction generation, metrics, dataset generation, the lock-step env."""
