# python scripts/ablate.py suite=table1_quick [launcher=slurm launcher.partition=gpu] [train overrides]
#        [report_dir=DIR] [only=[row or run name,...]] [report_only=true]
# Trains (or resumes) every run of experiments/<suite>.yaml, evaluates each on the suite's test
# data, and writes table.md / table.tex / table.csv. A run whose run_key.json (hash of its resolved
# config + the code version) matches is skipped; a stale one moves to stale/ and reruns.
defaults:
  - train
  - _self_
  - launcher: local   # local | submitit_local | slurm: each (row, seed) one job

task_name: ablate
suite: table1_quick
report_dir: null   # default: paths.output_dir
only: null         # run only these rows (names or slugs)
report_only: false # write the table from the runs already done, train nothing

paths:
  output_dir: ${paths.root_dir}/outputs/ablate/${suite}
