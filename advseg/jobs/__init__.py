"""Jobs: where a suite's or a study's runs execute (here, submitit, SLURM), and the ablation suites."""
