"""Manipulation-parameter predictions from the active model."""
