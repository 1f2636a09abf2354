# Every job in this process, one after another (advseg.cli.launcher.LauncherConfig).
name: local
max_parallel: 1
timeout_min: 720
partition: null
gpus_per_job: 0
cpus_per_job: null
mem_gb: null
nodes: 1
tasks_per_node: 1
folder: null          # submitit's job files and logs; null: <paths.output_dir>/jobs
poll_s: 5.0
setup: []
slurm_additional_parameters: {}
