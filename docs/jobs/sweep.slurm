#!/bin/bash
#SBATCH --job-name=rafsim-sweep
#SBATCH --array=1-8
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
#SBATCH --output=out/sweep-%a.log
# Each array task plays its eighth of the 100 pairs, two matches at a time (one per core).
export RAYON_NUM_THREADS=$SLURM_CPUS_PER_TASK
rafsim match levels/scenarios/round3_analytic.ron --seeds 1..50 \
    --localizer analytic-ekf,ml2-ekf --csv out/shard-$SLURM_ARRAY_TASK_ID.csv
# Then, once all are done (e.g. sbatch --dependency=afterok:JOBID):
#   rafsim match levels/scenarios/round3_analytic.ron --seeds 1..50 \
#       --localizer analytic-ekf,ml2-ekf --csv sweep.csv --merge out/shard-*.csv
