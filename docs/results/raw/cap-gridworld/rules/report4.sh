#!/usr/bin/env bash
# Round 4 report (runs/gridworld-tuning/RULE4.md): the selected setting and the default on seeds 16, 17, 18.
cd "$(dirname "$0")/../.."
export OMP_NUM_THREADS=1
for seed in 16 17 18; do
  out=runs/cap-gridworld/r4-seed$seed-exact
  [ -f $out/summary.json ] || .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed $seed --workers 1 \
    --kappa-rule pi --kappa-lr 1 --search-scale 1 --cost-feedback exact --setpoint-margin 0.01 --out $out --no-progress > $out.log 2>&1
  out=runs/cap-gridworld/r4-seed$seed-default
  [ -f $out/summary.json ] || .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed $seed --workers 1 \
    --out $out --no-progress > $out.log 2>&1
done
echo "report4 done $(date)" >> runs/cap-gridworld/report4.log
