# CRG with the official code's search: one 8^3 cubic lattice of +-200 mm around each coarse
# centre, plus coarse queries along the rays of unmatched 2D centre candidates.
defaults:
  - crg
  - _self_

search:
  mode: official
