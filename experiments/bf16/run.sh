#!/usr/bin/env bash
# Issue 12: bf16 hidden layers vs fp32 on cheetah-2to3 at the main job's budget (12 000 steps), seeds 0-2.
cd /work/main && . .venv/bin/activate
one() {  # dtype seed
  out=runs/bf16/$1-s$2
  [ -f $out/summary.json ] || coil train --config runs/bf16/demo-config.json --seed $2 --out $out \
      --no-progress --set sac.hidden_dtype=$1 > $out.log 2>&1
  coil evaluate $out --episodes 10 > $out.eval.txt 2>&1
}
for s in 0 1 2; do one float32 $s & one bfloat16 $s; wait; done
echo done
