"""Idempotent submissions: an `Idempotency-Key` makes a retried POST answer what the first one did."""
