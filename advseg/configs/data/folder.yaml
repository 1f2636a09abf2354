# A dataset folder in the AdvSeg format (see README): data.root=DIR [data.test_root=DIR].
defaults:
  - sim
  - _self_
source: folder   # a real dataset: it must exist with dataset.json; nothing is simulated into it
root: ???
simulate: null
