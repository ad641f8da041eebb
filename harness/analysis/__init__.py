"""What a run or a batch of runs shows: metrics, comparisons with reference traces, sweeps, end stops, sensing."""
