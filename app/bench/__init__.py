"""Benchmarks behind `irmkg bench ...`: the paper's evaluations and the speed targets."""
