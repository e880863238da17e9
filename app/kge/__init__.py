"""SI-HAKE: hierarchy-aware knowledge-graph embedding with synaptic intelligence for continual sessions."""
