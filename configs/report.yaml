# python scripts/report.py runs=DIR [baseline=NAME] [paths.output_dir=OUT]
defaults:
  - _self_
  - paths: default
  - override hydra/job_logging: stdout

task_name: report
runs: ???
baseline: null
order: null

hydra:
  run:
    dir: ${paths.output_dir}
  job:
    chdir: false
