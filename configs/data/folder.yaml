# A dataset folder in the AdvSeg format (see README): data.root=DIR [data.test_root=DIR].
defaults:
  - sim
  - _self_
root: ???
simulate: null
