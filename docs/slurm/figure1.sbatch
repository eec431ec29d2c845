#!/bin/bash
# The full Figure 1 sweep (13 curves x 50 seeds = 650 runs) as a Slurm job array of 20 shards.
# docs/slurm/README.md says how to run it; tests/slurm/check.sh runs this very file on a
# one-node Slurm (TUTELAGE_SLURM=1 ./run-tests).
#
# From the repository's root (a job runs in the folder it was submitted from):
#   cargo build -p host-sim --release            # once, on a login node (or in a build job)
#   mkdir -p logs
#   jid=$(sbatch --parsable docs/slurm/figure1.sbatch)
#   sbatch --dependency=afterok:$jid --output=logs/fig1-merge-%j.out --wrap \
#       "./target/release/host-sim merge results/shards/* --out results"
#
# Each task runs the runs i with i mod N = K-1 of the sweep on its CPUs; `merge` checks that
# every shard is there exactly once and writes the same runs.csv, summary.json and plots an
# unsharded `host-sim experiment` writes. Any scheduler that hands out an index works the same
# way: run `--shard K/N` for K = 1..N, then `merge`.
#
# Another sweep or split, without editing this file (sbatch passes the environment and the
# arguments after the file's name on to the job; its own options override the lines below):
#   arguments            `host-sim experiment` options that choose the sweep (default: the
#                        full Figure 1, `--panel all --seeds 50 --episodes 100`); e.g.
#                        `--panel b --seeds 8` or `--config my-sweep.toml`
#   TUTELAGE_SHARDS      N, the number of shards (default 20); the array must be 1-N
#   TUTELAGE_OUT         where shard K writes, as $TUTELAGE_OUT/K (default results/shards)
#   TUTELAGE_HOST_SIM    the binary (default ./target/release/host-sim)
# e.g. panel B, 8 seeds, 4 shards:
#   TUTELAGE_SHARDS=4 sbatch --array=1-4 docs/slurm/figure1.sbatch --panel b --seeds 8
# N is given rather than read from the array so that a failed shard can be run again alone:
#   sbatch --array=7 docs/slurm/figure1.sbatch
#SBATCH --job-name=tutelage-fig1
#SBATCH --array=1-20
#SBATCH --cpus-per-task=4
#SBATCH --mem=1G
#SBATCH --time=01:00:00
#SBATCH --output=logs/fig1-%A_%a.out
set -euo pipefail
N=${TUTELAGE_SHARDS:-20}
K=${SLURM_ARRAY_TASK_ID:?"submit this file as a job array (sbatch --array=1-N)"}
if ! [ "$K" -ge 1 ] || ! [ "$K" -le "$N" ]; then
  echo "array task $K is not a shard of $N: give --array=1-N with TUTELAGE_SHARDS=N" >&2
  exit 2
fi
if [ $# -eq 0 ]; then
  set -- --panel all --seeds 50 --episodes 100
fi
"${TUTELAGE_HOST_SIM:-./target/release/host-sim}" experiment "$@" \
    --shard "$K/$N" --threads "${SLURM_CPUS_PER_TASK:-1}" --quiet \
    --out "${TUTELAGE_OUT:-results/shards}/$K"
