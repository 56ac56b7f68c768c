#!/bin/bash
# The a1_thermal recipe, three seeds side by side on one GPU of a cluster node (docs/TRAINING.md):
#
#   sbatch scripts/slurm/train_a1_thermal.sbatch          # from the project root, once per job
#
# Each job trains for MINUTES and stops with a checkpoint; submitting it again resumes every seed from
# its run folder under logs/a1_thermal/ until each reaches the task's 1500 iterations. Adapt the
# #SBATCH lines (partition, account, GPU type) and the environment line to your cluster.
#SBATCH --job-name=a1_thermal
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=16
#SBATCH --mem=64G
#SBATCH --time=02:00:00
#SBATCH --output=logs/slurm/%x-%j.out
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
# The environment with `pip install -e .` done, e.g. one of:
#   module load python/3.11 && source .venv/bin/activate
#   source "$HOME/miniforge3/bin/activate" legged_thermal
# A wall-time budget under the job's time limit (2 h), leaving time for the kernel compile and packing;
# at the time limit Slurm sends SIGTERM, on which train.py saves a checkpoint, too.
MINUTES=105
bash scripts/train_seeds.sh --minutes "$MINUTES" --out logs/packed a1_thermal s1:1 s2:2 s3:3
