# Each job a subprocess through submitit's local executor (the same job files and logs as on SLURM),
# at most max_parallel at a time.
defaults:
  - local
  - _self_

name: submitit_local
max_parallel: 2
