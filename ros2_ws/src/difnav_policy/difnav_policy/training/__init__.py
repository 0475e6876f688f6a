"""Training of the DifNav policy from episode bags."""
