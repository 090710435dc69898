"""Sweeps: many variants of a base scenario, batched in one Simulation each, locally or on
Ray."""
