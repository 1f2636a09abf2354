# Misalignment monitor (advseg.needle.MonitorConfig); the paper: N_ring = 25, T_mis = 40 %.
n_ring: 25
t_mis: 0.4
min_history: 5
direction: decrease        # decrease (a shrinking needle) | both (the paper's literal reading)
freeze_when_flagged: true  # keep flagged lengths out of the ring buffer
