"""Writing results (atomically, never over a good one) and reporting progress."""
