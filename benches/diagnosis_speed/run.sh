#!/usr/bin/env bash
# Benchmark of issue 7 (speed line): a part-level diagnosis of a ~30k-DOF part against 60 FRFs.
# 1. the measurement: the diagnose-bench part at refinement 2 (28k DOF) is the diagnosed model;
#    the truth is refinement 3 (87k DOF) with a hidden 4 % ring mass at 0.3 L; accelerance FRFs
#    at 20 triaxial points (4 stations x 5 around) for 3 references = 60 point-reference FRFs
#    (180 scalar), 0.5 % noise, 1 % calibration gains (examples/diagnosis_speed_measurement.rs);
# 2. `rotorcms diagnose` end to end (identification, typing, discretization estimate at
#    refinement 3, fits, report), timed, with 1, 3 and 5 candidate effects; the stated noise
#    0.02 % is what the identification supports in diagnose-bench (0.01-0.05 %).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=benches/diagnosis_speed/out
cargo build --release --bin rotorcms --example diagnosis_speed_measurement
[ -f $OUT/frf.uff ] || ./target/release/examples/diagnosis_speed_measurement $OUT 2
uptime
for effects in added_mass density,added_mass,local_stiffness_loss youngs_modulus,density,outer_diameter,added_mass,local_stiffness_loss; do
  n=$(echo $effects | tr ',' '\n' | wc -l)
  /usr/bin/time -v ./target/release/rotorcms diagnose $OUT/part.toml --measured $OUT/frf.uff --effects $effects --noise-pct 0.02 --json $OUT/result_$n.json > $OUT/report_$n.txt 2> $OUT/time_$n.txt
  grep -E "Elapsed|Maximum resident|User time|System time" $OUT/time_$n.txt
  uptime
done
