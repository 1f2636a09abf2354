# Each job a SLURM job through submitit: launcher.partition=gpu launcher.gpus_per_job=1 launcher.timeout_min=720
# launcher.max_parallel=8. For trainer=ddp: launcher.tasks_per_node=<GPUs> (one task per GPU) and
# launcher.nodes=<N> with trainer.devices=<GPUs> trainer.num_nodes=<N>; Lightning reads the SLURM environment.
defaults:
  - local
  - _self_

name: slurm
max_parallel: 8
gpus_per_job: 1
cpus_per_job: 8
mem_gb: 32
partition: null
setup: []             # e.g. ["module load cuda", "source .venv/bin/activate"]
slurm_additional_parameters: {}   # any sbatch option, e.g. {account: myproj, qos: normal}
