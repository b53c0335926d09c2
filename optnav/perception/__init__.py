"""Perception: U-Net path segmentation, bird's-eye view, boundary fitting, ground mapping."""
