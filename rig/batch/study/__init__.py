"""The readings study: every reading of the paper that moves Table 3, over the paper's cases, controllers and seeds
(docs/readings.md).
"""
