# python scripts/ablate.py suite=table1_quick [train overrides] [report_dir=DIR] [only=[name,...]]
# Trains (or resumes) every run of experiments/<suite>.yaml, evaluates each on the suite's test
# data, and writes table.md / table.tex / table.csv. Finished runs are skipped.
defaults:
  - train
  - _self_

task_name: ablate
suite: table1_quick
report_dir: null   # default: paths.output_dir
only: null         # run only these rows (names or slugs)

paths:
  output_dir: ${paths.root_dir}/outputs/ablate/${suite}
