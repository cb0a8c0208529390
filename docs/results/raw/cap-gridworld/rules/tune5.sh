#!/usr/bin/env bash
# Round 5 tuning (RULE5.md), on the tuning draw only (--seed 100, never reported).
cd "$(dirname "$0")/../.."
export OMP_NUM_THREADS=1
for m in 0.02 0.015 0.03; do
  out=runs/gridworld-tuning/r5-exact-lr1-decay-m$m
  [ -f $out/summary.json ] && continue
  .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed 100 --workers 1 --kappa-rule pi \
    --kappa-lr 1 --search-scale 1 --cost-feedback exact --setpoint-margin $m --setpoint-decay sqrt_data --out $out --no-progress > /dev/null 2>&1
  python3 -c "import json; m=json.load(open('$out/summary.json'))['methods']; c=m['cap']; print('exact lr 1 decay m0 $m', c['violations'], c['simulations_with_violations'], round(c['final_return_ratio'],4), round(c['final_cost'],4), 'fixed:', {k: (v['violations'], round(v['final_return_ratio'],4)) for k, v in m.items() if k.startswith('kappa')})" >> runs/gridworld-tuning/tune5.log
done
echo "tune5 done $(date)" >> runs/gridworld-tuning/tune5.log
