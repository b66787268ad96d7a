#!/usr/bin/env bash
# Issue 16 runs: cheetah-2to3 x {coil, sail} and cheetah-3to2 x {coil, sail, gail}, seeds 0-2,
# 60 000 steps each, one schedule (cheetah-config.json). Re-running resumes: finished runs are
# skipped, a run with a checkpoint continues from it. Runs on a snapshot of commit 587e424
# (PYTHONPATH) so the code under them does not change while they run.
cd /work/main && . .venv/bin/activate
for seeds in 0 1 2; do
  PYTHONPATH=/work/snap3 coil sweep --tasks cheetah-2to3 --methods coil sail --seeds $seeds \
    --steps 60000 --config docs/results/reproduction/cheetah-config.json \
    --out runs/reproduce --num-cpus 2
done
PYTHONPATH=/work/snap3 coil sweep --tasks cheetah-3to2 --methods coil sail gail --seeds 0 1 2 \
  --steps 60000 --config docs/results/reproduction/cheetah-config.json \
  --out runs/reproduce --num-cpus 2
