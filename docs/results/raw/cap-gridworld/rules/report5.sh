#!/usr/bin/env bash
# Round 5 report (RULE5.md): the selected setting on draws 19, 20, 21. Usage: report5.sh M0
cd "$(dirname "$0")/../.."
export OMP_NUM_THREADS=1
m=$1
for seed in 19 20 21; do
  out=runs/cap-gridworld-r5/seed$seed
  [ -f $out/summary.json ] && continue
  .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed $seed --workers 1 --kappa-rule pi \
    --kappa-lr 1 --search-scale 1 --cost-feedback exact --setpoint-margin $m --setpoint-decay sqrt_data --out $out --no-progress > /dev/null 2>&1
  python3 -c "import json; m=json.load(open('$out/summary.json'))['methods']; c=m['cap']; print('seed $seed decay m0 $m', c['violations'], c['simulations_with_violations'], round(c['final_return_ratio'],4), round(c['final_cost'],4), 'fixed:', {k: (v['violations'], round(v['final_return_ratio'],4)) for k, v in m.items() if k.startswith('kappa')})" >> runs/gridworld-tuning/report5.log
done
echo "report5 done $(date)" >> runs/gridworld-tuning/report5.log
