#!/usr/bin/env bash
# Issue 16 groundwork: cheetah-2to3 x {coil, sail} x seeds 0-2, 60 000 steps, seed pairs first.
cd /work/main && . .venv/bin/activate
for seeds in 0 1 2 "0 1 2"; do
  PYTHONPATH=/work/snap3 coil sweep --tasks cheetah-2to3 --methods coil sail --seeds $seeds \
    --steps 60000 --config docs/results/reproduction/cheetah-config.json \
    --out runs/reproduce --num-cpus 2
done
