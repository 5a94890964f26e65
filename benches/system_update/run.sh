#!/usr/bin/env bash
# Benchmark of issue 6 (speed line): a 10-parameter update of the default machine.
# 1. the "measured" modes: the default machine with 10 fields changed (truth below), modes
#    1-16 and 20-22 at rest (3-400 Hz) with damping ratios and shapes at the four sensors
#    (17-19, the coupled rig/core-bit modes at 330-345 Hz, mix under the perturbation and four
#    sensors cannot tell them apart: MAC pairing would be ambiguous);
# 2. the update from the nominal file, timed.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --bin rotorcms --example system_measurement
./target/release/examples/system_measurement substructures/coring_tool.toml benches/system_update/measured.toml \
  tip_y,tip_x,tip_y_abs,handle_y 1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,20,21,22 \
  'connector.hand_arm.stiffness[0]=2.76e4' 'connector.hand_arm.stiffness[1]=1.62e4' 'connector.hand_arm.stiffness[2]=1.32e4' \
  'connector.hand_arm.damping[0]=216' 'connector.hand_arm.damping[1]=119' \
  'connector.rig_bracket.stiffness[0]=5.5e6' 'connector.rubber_joint.k_lateral=2.7e6' 'connector.motor_bearings.stiffness[0]=2.24e7' \
  'connector.shaft_bearing_front.radial_force*=1.1' 'connector.belt_2.strand_stiffness=5.52e4'
/usr/bin/time -v ./target/release/rotorcms update substructures/coring_tool.toml \
  --measured benches/system_update/measured.toml --params benches/system_update/params.toml \
  --json benches/system_update/result.json
