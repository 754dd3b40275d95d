#!/usr/bin/env bash
# One shard of a sweep, as a task of a Slurm job array (submit.sh submits it). Slurm sets
# SLURM_ARRAY_TASK_ID, which `--shard N` reads as the shard's index.
#SBATCH --job-name=incise-sweep
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=02:00:00
set -euo pipefail
shards=$1 dir=$2
shift 2
"${INCISE:-incise}" sweep "$@" --shard "$shards" --out "$dir/shard-$SLURM_ARRAY_TASK_ID" --force --quiet
