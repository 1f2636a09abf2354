# python scripts/check_data.py root=DIR
defaults:
  - paths: default
  - _self_
  - override hydra/job_logging: stdout

task_name: check_data
root: ???
report: null   # optional path of a JSON report
write_template: false  # write a dataset.json template into root (never over an existing one)

hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
