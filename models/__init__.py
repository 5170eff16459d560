"""Trajectory-error predictors (CNN-GRU, GRU, baselines), training, evaluation, compensation."""
