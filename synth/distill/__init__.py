"""Distillation: one specialist per regime, a router on the smoothed labels, a monolithic student."""
