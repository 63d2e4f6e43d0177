ugvhdl: 1
name: multirate_held
description: >
  Blocks at lower rates whose output is their state register (a delay, a forward integrator), read with
  'transition: hold' on every sample (issue 22, item 5): the hardware must hold what each output last, as the
  models do, not the state stored since; with phases, initial values, three samples of delay and a feedback
  loop through a slow delay. tests/test_rates.py flies it on every backend.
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
  - name: z                          # the issue's delay at 1/3, read with hold
    type: delay
    rate: 1/3
    inputs: {in: {from: velocity, transition: sample}}
  - name: fwd                        # a forward integrator at 1/3, phase 1, from 0.25
    type: integrator
    integration: forward
    rate: 1/3
    phase: 1
    init: 0.25
    inputs: {in: {from: velocity, transition: sample}}
    format: control
  - name: z3                         # three samples of its own at 1/2, phase 1, from 0.125
    type: delay
    rate: 1/2
    phase: 1
    samples: 3
    init: 0.125
    inputs: {in: {from: velocity, transition: sample}}
  - name: zi                         # at 1/3, phase 2, from -0.5
    type: delay
    rate: 1/3
    phase: 2
    init: -0.5
    inputs: {in: {from: velocity, transition: sample}}
  - name: loop_sum                   # a feedback loop through a slow delay: read before it steps
    type: add
    inputs: {a: velocity, b: {from: fb, transition: hold}}
    format: control
    overflow: saturate
  - name: fb
    type: delay
    rate: 1/2
    init: 0.5
    inputs: {in: {from: loop_sum, transition: sample}}
  - name: loop_seen                  # loop_sum of each sample, in the trace
    type: delay
    inputs: {in: loop_sum}
  - name: mix
    type: expr
    inputs:
      a: {from: z, transition: hold}
      b: {from: fwd, transition: hold}
      c: {from: z3, transition: hold}
      d: {from: zi, transition: hold}
      e: loop_sum
      f: loop_seen
    outputs:
      out: {format: control, overflow: saturate}
    do: out = 1 - ((a + b + c + d + e + f) >> 4)
  - name: speed_ctl
    type: pi_controller
    inputs: {in: mix}
    format: control
    kp: 0.15
    ki: 0.006
