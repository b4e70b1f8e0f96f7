"""Frequency-aware partitioned surrogate: mode classifier, residual MLPs, training, metrics."""
