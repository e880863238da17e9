"""The object world: the physical ground truth of the factory's objects (never seen by the graph)."""

from sim_worker.world.catalog import Component, ObjectInstance, ObjectWorld, load_world

__all__ = ["Component", "ObjectInstance", "ObjectWorld", "load_world"]
