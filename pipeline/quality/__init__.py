"""Data quality of the tracked bodies of a run: rate, jitter, lost intervals, gaps, noise."""
