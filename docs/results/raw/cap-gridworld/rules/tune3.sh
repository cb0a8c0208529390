#!/usr/bin/env bash
# Round 3 tuning (RULE3.md), on the tuning draw only (--seed 100, never reported).
cd "$(dirname "$0")/../.."
export OMP_NUM_THREADS=1
for lr in 0.3 1 3 10; do
  out=runs/gridworld-tuning/r3-exact-lr$lr
  [ -f $out/summary.json ] && continue
  .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed 100 --workers 1 --kappa-rule pi \
    --kappa-lr $lr --search-scale 1 --cost-feedback exact --out $out --no-progress > /dev/null 2>&1
  python3 -c "import json; m=json.load(open('$out/summary.json'))['methods']; c=m['cap']; print('exact $lr', c['violations'], c['simulations_with_violations'], round(c['final_return_ratio'],4), round(c['final_cost'],4), 'kappa0.1:', m['kappa=0.1']['violations'], round(m['kappa=0.1']['final_return_ratio'],4))" >> runs/gridworld-tuning/tune3.log
done
echo "tune3 done $(date)" >> runs/gridworld-tuning/tune3.log
