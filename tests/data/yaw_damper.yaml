# A design that reads no position and no heading: it damps the yaw rate (from the gyro) towards a slow turn
# and holds the speed (tests/test_plant_signals.py).
ugvhdl: 1
name: yaw_damper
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
  control: s32.16
inputs:
  velocity: {format: control}
  yaw_rate: {format: control}
outputs:
  steering: {from: steer, format: control}
  motor_voltage: {from: speed_ctl, format: control}
blocks:
  - name: bias
    type: constant
    format: control
    value: 0.2
  - name: yaw_error
    type: sub
    inputs: {a: bias, b: yaw_rate}
    format: control
    overflow: saturate
  - name: steer
    type: p_controller
    inputs: {in: yaw_error}
    format: control
    kp: 0.5
    limit: 30 deg
  - name: speed_setpoint
    type: constant
    format: control
    value: 2.0
  - name: speed_error
    type: sub
    inputs: {a: speed_setpoint, b: velocity}
    format: control
    overflow: saturate
  - name: speed_ctl
    type: pi_controller
    inputs: {in: speed_error}
    format: control
    kp: 0.15
    ki: 0.002
