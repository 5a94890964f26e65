#!/usr/bin/env bash
# System updating from a UFF on the default machine (issue 6): "measured" modes 1-16 and
# 20-22 at rest of the default coring tool with five connector fields changed (the truth of
# tests/updating_system.rs), written as UFF 15 + 55 (two accelerometer nodes, tip and rear
# handle, x/y/z each, 2 mm off the sensor positions along x, y and z: 3.46 mm), mapped to the
# sensors by position and updated from the nominal file with the five parameters.
# The system file is the default machine plus absolute x/z sensors at the two points
# (accelerometers measure absolute motion; the file's tip_x/tip_y are relative to the housing).
set -euo pipefail
cd "$(dirname "$0")/../.."
d=benches/system_update_uff
sed 's#"\.\./reductions/#"../../reductions/#' substructures/coring_tool.toml > $d/coring_tool_accel.toml
cat >> $d/coring_tool_accel.toml <<'TOML'

# Absolute sensors of the two accelerometers (benches/system_update_uff).
[[sensor]]
name = "tip_x_abs"
point = "core_bit.tip"
direction = [1.0, 0.0, 0.0]

[[sensor]]
name = "handle_x"
point = "housing"
at = [0.0, 0.05, 0.32]
direction = [1.0, 0.0, 0.0]

[[sensor]]
name = "handle_z"
point = "housing"
at = [0.0, 0.05, 0.32]
direction = [0.0, 0.0, 1.0]
TOML
cargo build --release --bin rotorcms --example system_measurement
ROTORCMS_NODE_OFFSET_MM=2 ./target/release/examples/system_measurement $d/coring_tool_accel.toml $d/measured.uff \
  tip_y_abs,handle_y 1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,20,21,22 \
  'connector.hand_arm.stiffness[0]=2.76e4' 'connector.hand_arm.damping[1]=119' \
  'connector.rig_bracket.stiffness[0]=5.5e6' 'connector.rubber_joint.k_lateral=2.7e6' \
  'connector.shaft_bearing_front.radial_force*=1.1'
/usr/bin/time -v ./target/release/rotorcms update $d/coring_tool_accel.toml \
  --measured $d/measured.uff --params $d/params.toml --json $d/result.json
