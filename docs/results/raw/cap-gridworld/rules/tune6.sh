#!/usr/bin/env bash
# Round 6 tuning (RULE6.md), on the tuning draw only (--seed 100, never reported).
cd "$(dirname "$0")/../../../../.."
export OMP_NUM_THREADS=1
mkdir -p runs/gridworld-tuning
for z in 2.5 1.5 4; do
  out=runs/gridworld-tuning/r6-exact-lr1-std$z
  [ -f $out/summary.json ] && continue
  .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed 100 --workers 1 --kappa-rule pi \
    --kappa-lr 1 --search-scale 1 --cost-feedback exact --setpoint-std $z --out $out --no-progress > $out.log 2>&1
  .venv/bin/python -c "import json; m=json.load(open('$out/summary.json'))['methods']; c=m['cap']; print('exact lr 1 std z $z', c['violations'], c['simulations_with_violations'], round(c['final_return_ratio'],4), round(c['final_cost'],4), 'margin first/last', round(0.1-c['setpoint'][0],4), round(0.1-c['setpoint'][-1],4), 'fixed:', {k: (v['violations'], round(v['final_return_ratio'],4)) for k, v in m.items() if k.startswith('kappa')})" >> runs/gridworld-tuning/tune6.log
done
echo "tune6 done $(date)" >> runs/gridworld-tuning/tune6.log
