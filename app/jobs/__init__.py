"""Simulation jobs: a database-backed queue that workers lease tasks from, and the outcome history."""
