"""A literate reference implementation of LongDanceDiff: long-term dance generation with a conditional diffusion model

Modules:

- `longdancediff.evaluate`: `evaluate` scores sets of dances with the metrics of notebook 10; `evaluate_dirs` reads them from disk, picks the paper's 40 test pieces, prints our rows beside the paper's and writes CSV and JSON.
- `longdancediff.metrics`: Table 1's columns (FID_k, FID_g, Dist_k, Dist_g, Beat Align, Freezing rate), three measures beyond the paper (PFC, foot sliding, boundary jerk) and how a generated set moves against its data (speed, glitches, seams, sliding), each checked on dances with known answers."""

__version__ = "0.1.0"
