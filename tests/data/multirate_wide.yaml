ugvhdl: 1
name: multirate_wide
description: >
  An expr block at 1/2 with an unformatted output of 192 bits (a sixth power), held on every sample (issue 22,
  item 9): the held register is wider than 64 bits on every backend. tests/test_rates.py flies it.
clock_hz: 50_000_000
sample_period: 0.1
time_limit: 5.0
plant:
  model: rc_truck
  params: {R: 0.5, L: 0.001, Kt: 1.5, Kv: 2.0, B: 3.0, J: 0.05, N: 1.0, r: 0.05, M: 1.2,
           wheelbase: 0.33, steer_limit: 30 deg}
missions:
  square: {x: [20, 20, 0, 0], y: [0, 20, 20, 0]}
formats:
  position: s12.4
  control: s32.16
  angle: s32.16
inputs:
  x: {format: position}
  y: {format: position}
  heading: {format: angle}
  velocity: {format: control}
outputs:
  steering: {from: heading_ctl, format: angle}
  motor_voltage: {from: speed_ctl, format: control}
blocks:
  - name: planner
    type: mission_planner
    inputs: {x: x, y: y}
    format: position
    threshold: 1.5
  - name: dx
    type: sub
    inputs: {a: planner.x_sp, b: x}
  - name: dy
    type: sub
    inputs: {a: planner.y_sp, b: y}
  - name: bearing
    type: atan2
    inputs: {y: dy, x: dx}
    format: angle
    architecture: parallel
  - name: heading_error
    type: sub
    inputs: {a: bearing, b: heading}
  - name: heading_wrap
    type: wrap_angle
    inputs: {in: heading_error}
    format: angle
  - name: heading_ctl
    type: p_controller
    inputs: {in: heading_wrap}
    format: angle
    kp: 1.0
    limit: 30 deg
  - name: sixth                      # 192 bits, at 1/2: its held output is wider than 64 bits
    type: expr
    rate: 1/2
    inputs: {v: {from: velocity, transition: sample}}
    outputs: {out: }
    do: out = v * v * v * v * v * v
  - name: mix
    type: expr
    inputs: {w: {from: sixth, transition: hold}}
    outputs:
      out: {format: control, overflow: saturate}
    do: out = 1 - ((w >> 64) >> 36)
  - name: speed_ctl
    type: pi_controller
    inputs: {in: mix}
    format: control
    kp: 0.15
    ki: 0.006
