#!/usr/bin/env bash
# Round 4 tuning (RULE4.md), on the tuning draw only (--seed 100, never reported).
cd "$(dirname "$0")/../.."
export OMP_NUM_THREADS=1
for lr in 1 3; do for m in 0.003 0.006 0.01; do
  out=runs/gridworld-tuning/r4-exact-lr$lr-m$m
  [ -f $out/summary.json ] && continue
  .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed 100 --workers 1 --kappa-rule pi \
    --kappa-lr $lr --search-scale 1 --cost-feedback exact --setpoint-margin $m --out $out --no-progress > /dev/null 2>&1
  python3 -c "import json; m=json.load(open('$out/summary.json'))['methods']; c=m['cap']; print('exact lr $lr m $m', c['violations'], c['simulations_with_violations'], round(c['final_return_ratio'],4), round(c['final_cost'],4), 'kappa0.1:', m['kappa=0.1']['violations'], round(m['kappa=0.1']['final_return_ratio'],4))" >> runs/gridworld-tuning/tune4.log
done; done
echo "tune4 done $(date)" >> runs/gridworld-tuning/tune4.log
