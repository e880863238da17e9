"""Model versions: artifacts kept in the database, activation and rollback, hot swap in API processes."""
