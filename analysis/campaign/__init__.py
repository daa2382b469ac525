"""Running campaigns: tables, the resumable runner, result records, executors (local, SLURM)."""
