"""The read-only dashboard for engineers and managers: the outcome history (the paper's Table 4, live),
learning sessions, knowledge-graph statistics (Tables 1–2) and the Fig. 3 picture of the embeddings."""
