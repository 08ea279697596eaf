"""Experiments: variants, seeded trials, schedulers, sweeps, metrics and reports (spec §6)."""
