"""The metrics, the lowest layer of :mod:`evaluate` (NumPy and SciPy only): tracking metrics on recorded time
series (:mod:`~evaluate.metrics.tracking`) and the statistics of learned policies over training seeds
(:mod:`~evaluate.metrics.rl_stats`)."""
