# A small design with one choice of architecture (the bearing CORDIC, short), so that the design-space report
# of `ugvhdl build` can be tested quickly (tests/test_design_space.py): it steers towards a fixed point.
ugvhdl: 1
name: bearing_only
clock_hz: 100_000_000
sample_period: 0.1
time_limit: 3.0
plant:
  model: rc_truck
  params: {R: 0.5, L: 0.001, Kt: 1.5, Kv: 2.0, B: 3.0, J: 0.05, N: 1.0, r: 0.05, M: 1.2, wheelbase: 0.33, steer_limit: 30 deg}
  initial: {x: 0.0, y: 0.0, heading: 0.0, velocity: 1.0}
missions:
  line: {x: [100], y: [0]}
formats:
  position: s12.4
  angle: s16.12
  control: s16.8
inputs:
  x: {format: position}
  y: {format: position}
outputs:
  steering: {from: bearing, format: angle}
  motor_voltage: {from: voltage, format: control}
blocks:
  - name: bearing
    type: atan2
    inputs: {y: y, x: x}
    format: angle
    iterations: 6
    width: 14
  - name: voltage
    type: constant
    format: control
    value: 2.0
