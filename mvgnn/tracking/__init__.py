"""Identities over time (empty until its features land): association of a frame's people to
the tracks so far, the motion model and a track's life (born, kept through misses, ended);
smoothing and gap filling of a track's poses; track-seeded search hints (where the next
frame's people are expected, for the search to start from). It works on the estimators'
poses and centres as they come out of a frame, and knows nothing of the models' internals
or of file formats.
"""

__all__ = []
