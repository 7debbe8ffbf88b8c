"""Data: the readers of the real formats (:mod:`mvgnn.data.readers`), and the frame record,
synthetic scenes, heatmaps and graph builders that feed the models.

Sub-modules import lazily: ``import mvgnn.data`` loads nothing heavy.
"""
