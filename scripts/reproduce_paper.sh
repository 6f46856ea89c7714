#!/usr/bin/env bash
# Regenerates docs/paper/ and docs/sweep/: the tables and figures shown in the README's "Reproducing the
# paper" and "Sweeps".
# Every number in docs/paper/ comes from this script's runs, with the controllers' equal-tuning
# defaults (cosim/wirestripper/tuned_gains.toml; `cosim tune` regenerates those, ~6 minutes). `cosim compare` runs each comparison as a
# sweep on a process pool of all cores (--workers/-j, or --dask, to choose otherwise).
set -euo pipefail
cd "$(dirname "$0")/.."
COSIM=${COSIM:-.venv/bin/cosim}
N=${N:-20}
out=docs/paper
mkdir -p "$out"
for s in constant_force_stiffness_jump sine_force_stiffness_jump ramp_force_stiffness_jump full_operation; do
    "$COSIM" compare "scenarios/$s.toml" -n "$N" -q --overwrite -o "results/paper/$s" > /dev/null
    cp "results/paper/$s/table.md" "$out/${s}_table.md"
    cp "results/paper/$s/rls_vs_general.png" "$out/${s}_rls_vs_general.png"
    cp "results/paper/$s/comparison_force.png" "$out/${s}_all_controllers.png"
done
cp results/paper/full_operation/comparison_force_supervisor.png "$out/full_operation_supervisor.png"
# accuracy against the thickness measurement's uncertainty, every controller with each stop
"$COSIM" compare scenarios/full_operation.toml -n "$N" -q --overwrite --sigma-sweep 10,25,50,100 \
    -o results/paper/accuracy_vs_sigma > /dev/null
cp results/paper/accuracy_vs_sigma/accuracy_vs_sigma.md results/paper/accuracy_vs_sigma/accuracy_vs_sigma.png "$out/"
"$COSIM" run scenarios/full_operation.toml --plot -o results/paper/full_operation_run > "$out/full_operation_run.txt"
cp results/paper/full_operation_run/position.png "$out/full_operation_position.png"
# the insulation sweep of the README's "Sweeps": its overview figure and report
mkdir -p docs/sweep
"$COSIM" sweep scenarios/insulation_sweep.toml -q --overwrite -o results/insulation_sweep > /dev/null
"$COSIM" report results/insulation_sweep > /dev/null
cp results/insulation_sweep/report/overview__cable.insulation_thickness.png docs/sweep/overview.png
cp results/insulation_sweep/report/report.md docs/sweep/report.md
echo "wrote $out/ and docs/sweep/"
