"""A literate reference implementation of LongDanceDiff: long-term dance generation with a conditional diffusion model

Modules:

- `longdancediff.metrics`: Table 1's columns (FID_k, FID_g, Dist_k, Dist_g, Beat Align, Freezing rate), three measures beyond the paper (PFC, foot sliding, boundary jerk), and the `evaluate` command behind them."""

__version__ = "0.1.0"
