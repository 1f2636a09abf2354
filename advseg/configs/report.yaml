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
  output_subdir: null   # the run folder keeps its own config.yaml; nothing of Hydra's is written into it
  job:
    chdir: false
