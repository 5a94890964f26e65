#!/usr/bin/env bash
# Withheld-effect benchmarks of the system-level diagnosis (issue 7) on the default machine:
# at rest (24 cases, seed 5) and in a run-up (30 cases seed 41, 20 cases seed 42). Results of
# the 2026-12-22 runs are in results/; docs/VERIFICATION.md gives the confusion matrices.
# About 45 min at rest and 25 + 10 min in a run-up on the 2-core machine.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=benches/diagnosis_system/out
mkdir -p $OUT
cargo build --release --bin rotorcms
./target/release/rotorcms diagnose-bench --system substructures/coring_tool.toml --cases 24 --seed 5 --json $OUT/at_rest_seed5.json
./target/release/rotorcms diagnose-bench --system substructures/coring_tool.toml --runup --cases 30 --seed 41 --json $OUT/runup_seed41.json
./target/release/rotorcms diagnose-bench --system substructures/coring_tool.toml --runup --cases 20 --seed 42 --json $OUT/runup_seed42.json
