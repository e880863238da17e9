"""IRMKG service: manipulation-parameter inference over an industrial robot manipulation knowledge graph."""
