# python scripts/tune.py hparams_search=paper [experiment=quickstart] [n_trials=20] [storage=URL] [worker_id=K]
#        [launcher=slurm n_workers=K]   (K worker jobs on one study; a journal file on a shared filesystem by default)
# Any training override applies to every trial. Re-running the same command continues the study.
defaults:
  - train
  - _self_
  - hparams_search: paper
  - launcher: local   # local | submitit_local | slurm: n_workers worker jobs on one shared study

task_name: tune
study_name: ${hparams_search.name}
n_trials: 20              # budget of the whole study, across all workers
storage: null             # null: a journal file in paths.output_dir; or sqlite:///f.db, postgresql://u@h/db
sampler:
  name: random            # random (the paper's) | tpe
  seed: 0                 # worker k uses seed + k
pruner:
  name: none              # none (the paper's full random search) | median | halving
  n_startup_trials: 3
  n_warmup_steps: 1
  min_resource: 1
  reduction_factor: 3
worker_id: 0
n_workers: 1              # with launcher=submitit_local|slurm: this many worker jobs, worker_id 0..n-1
timeout_s: null
create_only: false        # create the study and exit (before starting several workers)

paths:
  output_dir: ${paths.root_dir}/outputs/tune/${study_name}
