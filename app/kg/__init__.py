"""The knowledge graph: schema, store, seed."""
