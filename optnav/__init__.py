"""optnav: navigation of Ackermann-steered robots between crop rows.

Reproduces and extends Mwitta & Rains (2024): GPS + pure pursuit, U-Net + DWA, and their
hybrid, with NMPC / LTV-MPC trackers and a pymunk field simulator.
"""

__version__ = "0.1.0"
