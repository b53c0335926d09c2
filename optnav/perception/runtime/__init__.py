"""The per-frame pipeline: camera image → bird's-eye view → mask → boundaries → lane, goal point, obstacles."""
