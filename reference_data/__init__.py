"""Reference data of the FSMC reproduction: paper values, claims, ideal-sliding and oracle traces (see README.md).

The scripts here (oracle.py, generate_ideal_sliding.py) also run stand-alone; importing this package has no
side effects.
"""
