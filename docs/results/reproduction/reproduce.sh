#!/usr/bin/env bash
# Issue 16 runs: cheetah-2to3 x {coil, sail} and cheetah-3to2 x {coil, sail, gail}, seeds 0-2,
# 60 000 steps each, one schedule (cheetah-config.json). Re-running resumes: finished runs are
# skipped, a run with a checkpoint continues from it. Runs on a snapshot of commit 587e424
# (PYTHONPATH) so the code under them does not change while they run.
# The snapshot's training is the final code's (tiny runs of every method give identical tables;
# only the body BO reports changed, and coil reproduce evaluates both bodies). Afterwards:
# coil reproduce cheetah --collect runs/reproduce (copies finished runs in, evaluates, figures).
cd /work/main && . .venv/bin/activate
[ -d /work/snap3/coil ] || git worktree add --detach /work/snap3 587e424
# On a new machine runs/ is empty: seed it with the committed finished runs, so the sweeps
# below skip them instead of training them again.
for d in docs/results/reproduction/cheetah/*/*/s*; do
  rel=${d#docs/results/reproduction/cheetah/}
  [ -e "runs/reproduce/$rel" ] || { mkdir -p "runs/reproduce/$(dirname "$rel")" && cp -r "$d" "runs/reproduce/$rel"; }
done
for seeds in 0 1 2; do
  PYTHONPATH=/work/snap3 coil sweep --tasks cheetah-2to3 --methods coil sail --seeds $seeds \
    --steps 60000 --config docs/results/reproduction/cheetah-config.json \
    --out runs/reproduce --num-cpus 2
done
PYTHONPATH=/work/snap3 coil sweep --tasks cheetah-3to2 --methods coil sail gail --seeds 0 1 2 \
  --steps 60000 --config docs/results/reproduction/cheetah-config.json \
  --out runs/reproduce --num-cpus 2
