#!/usr/bin/env bash
# Round 6 report (RULE6.md): the selected z on the report draws fixed there (22, 23, 24), one process each.
# Usage: report6.sh Z
cd "$(dirname "$0")/../../../../.."
export OMP_NUM_THREADS=1
z=${1:?usage: report6.sh Z (the setting RULE6.md selected)}
for s in 22 23 24; do
  out=runs/cap-gridworld-r6/seed$s
  [ -f $out/summary.json ] && continue
  mkdir -p runs/cap-gridworld-r6
  .venv/bin/prudent reproduce cap-gridworld --simulations 100 --seed $s --workers 1 --kappa-rule pi --kappa-lr 1 \
    --search-scale 1 --cost-feedback exact --setpoint-std $z --out $out --no-progress > $out.log 2>&1 &
done
wait
