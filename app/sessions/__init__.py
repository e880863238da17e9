"""Learning sessions: validated uploads of new triples, queued for the trainer."""
