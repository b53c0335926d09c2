"""The simulated camera modes: oracle perception and the real-image error model (no torch)."""
