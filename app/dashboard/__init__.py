"""The dashboard for engineers and managers: the outcome history (the paper's Table 4, live) with the jobs
held for review (which a person releases or cancels there), learning sessions, knowledge-graph statistics
(Tables 1–2) and the Fig. 3 picture of the embeddings."""
