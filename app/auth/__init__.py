"""API keys with roles: admin, client, worker."""
