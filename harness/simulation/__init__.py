"""Simulation: the system description (system.py), its SSD form (ssd.py), and the sampled-data master that runs
any system of FMI 2.0 or 3.0 co-simulation FMUs, variables named as in FMI 2.0 (master.py)."""
