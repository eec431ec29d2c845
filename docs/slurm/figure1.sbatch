#!/bin/bash
# The full Figure 1 sweep (13 curves x 50 seeds = 650 runs) as a Slurm job array of 20 shards.
#
#   cargo build -p host-sim --release            # once, on a login node (or in a build job)
#   mkdir -p logs
#   jid=$(sbatch --parsable docs/slurm/figure1.sbatch)
#   sbatch --dependency=afterok:$jid --wrap \
#       "./target/release/host-sim merge results/shards/* --out results"
#
# Each task runs the runs i with i mod 20 = K-1 of the sweep on its CPUs; `merge` checks that
# every shard is there exactly once and writes the same runs.csv, summary.json and plots an
# unsharded `host-sim experiment` writes. Any scheduler that hands out an index works the same
# way: run `--shard K/N` for K = 1..N, then `merge`.
#SBATCH --job-name=tutelage-fig1
#SBATCH --array=1-20
#SBATCH --cpus-per-task=4
#SBATCH --mem=1G
#SBATCH --time=01:00:00
#SBATCH --output=logs/fig1-%A_%a.out
set -euo pipefail
N=20
K=${SLURM_ARRAY_TASK_ID}
./target/release/host-sim experiment --panel all --seeds 50 --episodes 100 \
    --shard "$K/$N" --threads "${SLURM_CPUS_PER_TASK:-1}" --quiet \
    --out "results/shards/$K"
