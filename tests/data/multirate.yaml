ugvhdl: 1
name: multirate
description: >
  The thesis' waypoint homing with blocks at three rates (docs/design-format.md, "Several rates"): the bearing
  at 1/2, the speed loop at 1/3 behind a ramp of the set point at 1/3, the heading loop on every sample. Each
  crossing between rates is explicit but one, which gets the warning; the tests fly it on every backend.

clock_hz: 50_000_000
sample_period: 0.1
time_limit: 120.0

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
  motor_voltage: {from: speed_ctl, format: control, transition: hold}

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
  - name: bearing                    # a serial CORDIC on every second sample (the odd ones)
    type: atan2
    rate: 1/2
    phase: 1
    inputs: {y: {from: dy, transition: sample}, x: {from: dx, transition: sample}}
    format: angle
    architecture: serial
  - name: heading_error              # every sample: the bearing held in between
    type: sub
    inputs: {a: {from: bearing, transition: hold}, b: heading}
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
  - name: cruise
    type: constant
    format: control
    value: 0.5
  - name: ramp                       # the set point: a slow integrator, limited at 4 m/s
    type: integrator
    rate: 1/3
    inputs: {in: cruise}
    format: control
    upper: 4.0
  - name: speed_error                # every sample (reads the slow ramp: the one crossing left implicit)
    type: sub
    inputs: {a: ramp, b: velocity}
    format: control
    overflow: saturate
  - name: speed_ctl                  # the PI loop at 1/3 of the sample rate
    type: pi_controller
    rate: 1/3
    inputs: {in: {from: speed_error, transition: sample}}
    format: control
    kp: 0.15
    ki: 0.006
