# GPS and dead reckoning for the thesis' RC truck (issue 13): the truck does not know where it is exactly. A GPS
# gives its position once a second (every 10th sample), with 0.5 m of noise, and loses 5 % of its fixes (the
# controller sees each reading's validity flag, x_valid and y_valid); between fixes the controller
# integrates the sensed wheel speed along the sensed heading (dead reckoning, 10 Hz). A fixed-gain Kalman filter
# fuses the two: its gain is the steady-state solution of the Riccati equation for the noise levels stated
# below, computed when the design is checked and quantised (`ugvhdl check` prints both). The estimate drives the
# thesis' planner, heading and speed controllers (rc_truck_expr.yaml's expr blocks) in place of the true position.
ugvhdl: 1
name: gps_dead_reckoning
description: >
  Position from 1 Hz GPS fused with 10 Hz dead reckoning (wheel speed, heading) by a fixed-gain Kalman filter,
  driving the thesis' waypoint planner, P heading controller and PI velocity controller.

clock_hz: 100_000_000
sample_period: 0.1
time_limit: 400.0

plant:
  model: rc_truck              # equations 4.1-4.8
  # The thesis gives no plant values and its reference [5] is not at hand. Its model leaves the motor free-running
  # (no load from the vehicle, no drag), so at a constant voltage the current settles and the truck accelerates at
  # a constant rate. The values below are effective (wheel-referred) values, chosen so that with the thesis' gains
  # the speed settles to its set point within a few seconds as in figure 15; the electrical time constant L/R of
  # 2 ms is that of a small brushed motor.
  params:
    R: 0.5                     # ohm, armature resistance (eq. 4.3)
    L: 0.001                   # H, armature inductance (eq. 4.3): L/R = 2 ms
    Kt: 1.5                    # N m/A, torque constant referred to the wheel (eq. 4.4, 4.5)
    Kv: 2.0                    # rad/s per V, voltage constant: back-EMF is omega/Kv (eq. 4.3)
    B: 3.0                     # N m s/rad, the viscous term of eq. 4.4 (written Kv in the thesis)
    J: 0.05                    # kg m^2, rotor and drive-train inertia referred to the wheel (eq. 4.4)
    N: 1.0                     # motor-to-wheel ratio N_mw (eq. 4.1); torque is already wheel-referred
    r: 0.05                    # m, tyre radius of a 1/10-scale truck (eq. 4.1)
    M: 1.2                     # kg, effective mass (eq. 4.2): with it the speed settles to 2 % in 2.6 s
    wheelbase: 0.33            # m, L of eq. 4.6-4.8, typical 1/10-scale truck
    steer_limit: 30 deg        # chapter 4.3: Ackerman steering limited to +-30 degrees
  initial: {x: 0.0, y: 0.0, heading: 0.0, velocity: 0.0}

missions:                      # figure 7: Xtraj / Ytraj
  star:
    x: [-70, 0, 70, -70, 70, -70]
    y: [-75, 30, -75, 0, 0, -75]
  double_loop:
    x: [0, -30, -50, -60, -75, -60, -50, -30, 0, 30, 50, 60, 75, 60, 50, 30, 0]
    y: [0, 50, 60, 50, 0, -50, -60, -50, 0, 50, 60, 50, 0, -50, -60, -50, 0]

sensors:
  x: {noise: 0.5, resolution: 0.01, rate: 1.0, dropout: 0.05}   # GPS: 0.5 m, 1 cm steps, one fix a second, 5 % lost
  y: {noise: 0.5, resolution: 0.01, rate: 1.0, dropout: 0.05}
  heading: {noise: 1 deg}                          # compass
  wheel_speed: {noise: 2.0}                        # odometry, rad/s of the wheel (0.1 m/s at the tyre)

formats:
  position: s12.4              # the thesis' X/Y format: the GPS inputs and the planner
  control: s32.16              # the thesis' controller path
  angle: s32.16
  est: s20.12                  # the estimate: +-128 m in 1/4096 m
  stride: s16.14               # the distance driven in one sample: +-2 m
  unit: s18.16                 # sine and cosine

inputs:
  x: {format: position}        # GPS
  y: {format: position}
  x_valid: {format: u1.0}       # 1 in a sample with a fresh GPS reading of x (no dropout, not held)
  y_valid: {format: u1.0}
  heading: {format: angle}
  velocity: {format: control}  # the speed loop's sensor, as in the thesis
  wheel_speed: {format: control}

outputs:
  steering: {from: heading_ctl, format: angle}
  motor_voltage: {from: speed_ctl, format: control}

blocks:
  - name: heading_dir          # the unit vector of the sensed heading
    type: sin_cos
    inputs: {in: heading}
    format: unit

  - name: estimator            # dead reckoning between fixes, a Kalman update at each fix (per axis)
    type: expr
    inputs: {gx: x, gy: y, fx: x_valid, fy: y_valid, v: wheel_speed, c: heading_dir.cos, s: heading_dir.sin}
    params:
      reach: {value: 0.005, format: s18.17}     # metres per sample per rad/s of the wheel: tyre radius 0.05 m x 0.1 s
      # dead-reckoning error per sample: 2 rad/s of wheel-speed noise (0.1 m/s, over 0.1 s: 0.01 m) and 1 deg of heading
      # noise at 5 m/s over 0.1 s (0.0087 m), 0.0133 m together: 0.015 m; a GPS fix: 0.5 m, every 10 samples
      k: {kalman: {process: 0.015, measurement: 0.5, every: 10}, format: s18.17}
    state:
      xh: est = 0                # the estimate (the truck starts at 0, 0)
      yh: est = 0
      mx: est = 0                # the motion of the previous sample, predicted into this one
      my: est = 0
    outputs:
      x: {format: position, rounding: round, overflow: saturate}
      y: {format: position, rounding: round, overflow: saturate}
    do: |
      xp = resize(xh + mx, est, round, saturate)
      yp = resize(yh + my, est, round, saturate)
      xn = select(fx, resize(xp + k * (gx - xp), est, round, saturate), xp)
      yn = select(fy, resize(yp + k * (gy - yp), est, round, saturate), yp)
      d = resize(v * reach, stride, round, saturate)
      xh = xn
      yh = yn
      mx = resize(d * c, est, round, saturate)
      my = resize(d * s, est, round, saturate)
      x = xn
      y = yn

  - name: planner              # waypoint ROM and index register (figure 13, equation 6.1), on the estimate
    type: mission_planner
    inputs: {x: estimator.x, y: estimator.y}
    format: position
    threshold: 1.0

  - name: to_waypoint          # the vector from the estimate to the waypoint, exact (s13.4)
    type: expr
    inputs: {xs: planner.x_sp, ys: planner.y_sp, px: estimator.x, py: estimator.y}
    outputs: {dx: , dy: }
    do: |
      dx = xs - px
      dy = ys - py

  - name: bearing              # atan2 by a CORDIC in vectoring mode
    type: atan2
    inputs: {y: to_waypoint.dy, x: to_waypoint.dx}
    format: angle
    iterations: 16
    width: 24

  - name: heading_ctl          # heading error wrapped to (-pi, pi], then equation 4.10 saturated at +-30 deg
    type: expr
    inputs: {b: bearing, h: heading}
    params:
      pi: {value: 3.141592653589793, format: s33.16}   # in the format of the exact difference b - h
      kp: 1.0
      limit: {value: 30 deg, format: angle}
    outputs:
      out: angle
    do: |
      e = b - h
      wrapped = resize(e + select(e > pi, -(pi << 1), select(e <= -pi, pi << 1, 0)), angle, truncate, saturate)
      out = clamp(resize(wrapped * kp, angle, truncate, saturate), -limit, limit)

  - name: speed_ctl            # PI velocity controller, equation 6.2 with trapezoidal integration
    type: expr
    inputs: {v: velocity}
    params:
      setpoint: {value: 5.0, format: control}   # m/s
      kp: 0.15
      ki: 0.002                # per sample
    state:
      acc: control = 0         # the sum of e + e_prev; the integral is acc / 2
      prev: control = 0        # the error of the previous sample
    outputs:
      out: {format: control, rounding: truncate, overflow: saturate}
    do: |
      e = resize(setpoint - v, control, truncate, saturate)
      acc_next = resize(acc + e + prev, control, truncate, saturate)
      acc = acc_next
      prev = e
      out = e * kp + ((acc_next * ki) >> 1)
