"""Baselines the paper compares against (§4.1, §4.3)."""
