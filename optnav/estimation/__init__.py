"""State estimation: EKF fusion (local and global) and the GPS (navsat) transform."""
