# Pure-pursuit path tracking for the thesis' RC truck (issue 13): the truck follows the mission's *path*, the
# segments between the waypoints, instead of homing onto each waypoint. A look-ahead point runs `lookahead`
# metres ahead of the truck's projection on the current segment (at most to its end), and the steering is the
# pure-pursuit law delta = atan(2 L sin(alpha) / ld) (L the wheelbase, alpha the look-ahead point's angle from
# the heading, ld the look-ahead distance), saturated at +-30 deg as in the thesis. The speed loop is a `pid`
# with clamping anti-windup and the thesis' gains. The planner and its threshold are the thesis'.
ugvhdl: 1
name: pure_pursuit
description: >
  Pure-pursuit path tracking along the mission's segments (sin_cos for the segment direction and for the
  look-ahead angle, three CORDIC atan2s) with a PID speed loop with anti-windup, for the thesis' RC truck.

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

formats:
  position: s12.4              # the thesis' X/Y format
  control: s32.16              # the thesis' controller path
  angle: s32.16
  distance: s18.8              # metres along and across a segment: +-512 m in 1/256 m
  unit: s18.16                 # sine and cosine

inputs:
  x: {format: position}
  y: {format: position}
  heading: {format: angle}
  velocity: {format: control}

outputs:
  steering: {from: steer, format: angle}
  motor_voltage: {from: speed_ctl, format: control}

blocks:
  - name: planner              # the thesis' waypoint planner; x_from/y_from: where the current segment starts
    type: mission_planner
    inputs: {x: x, y: y}
    format: position
    threshold: 1.0

  - name: segment              # the segment as a vector, and the truck relative to its start (exact, s13.4)
    type: expr
    inputs: {xs: planner.x_sp, ys: planner.y_sp, xf: planner.x_from, yf: planner.y_from, px: x, py: y}
    outputs: {sx: , sy: , rx: , ry: }
    do: |
      sx = xs - xf
      sy = ys - yf
      rx = px - xf
      ry = py - yf

  - name: segment_angle        # the direction of the segment
    type: atan2
    inputs: {y: segment.sy, x: segment.sx}
    format: angle

  - name: segment_dir          # its unit vector (cos, sin)
    type: sin_cos
    inputs: {in: segment_angle}
    format: unit

  - name: carrot               # the vector from the truck to the look-ahead point on the segment
    type: expr
    inputs: {sx: segment.sx, sy: segment.sy, rx: segment.rx, ry: segment.ry, c: segment_dir.cos, s: segment_dir.sin}
    params:
      lookahead: {value: 1.0, format: distance}  # m ahead of the truck's projection on the segment
    outputs:
      dx: {format: distance, overflow: saturate}
      dy: {format: distance, overflow: saturate}
    do: |
      along = resize(rx * c + ry * s, distance, truncate, saturate)
      length = resize(sx * c + sy * s, distance, truncate, saturate)
      t = max(min(along + lookahead, length), 0)
      dx = t * c - rx
      dy = t * s - ry

  - name: bearing              # the direction to the look-ahead point
    type: atan2
    inputs: {y: carrot.dy, x: carrot.dx}
    format: angle

  - name: alpha                # its angle from the heading, wrapped to (-pi, pi]
    type: expr
    inputs: {b: bearing, h: heading}
    params:
      pi: {value: 3.141592653589793, format: s33.16}
    outputs:
      out: angle
    do: |
      e = b - h
      out = resize(e + select(e > pi, -(pi << 1), select(e <= -pi, pi << 1, 0)), angle, truncate, saturate)

  - name: alpha_dir            # sin(alpha)
    type: sin_cos
    inputs: {in: alpha}
    format: unit

  - name: lateral              # 2 L sin(alpha), the numerator of the pure-pursuit law; 2 L sign(alpha) for a
                               # look-ahead point behind the truck (|alpha| > 90 deg), which turns it hardest
    type: expr
    inputs: {s: alpha_dir.sin, c: alpha_dir.cos}
    params:
      two_l: {value: 0.66, format: unit}      # twice the wheelbase, m
    outputs:
      out: {format: unit, rounding: round}
    do: |
      behind = c < 0
      out = select(behind, select(s < 0, -two_l, two_l), s * two_l)

  - name: lookahead_distance   # ld of the pure-pursuit law, m
    type: constant
    value: 1.0
    format: distance

  - name: steer_angle          # delta = atan(2 L sin(alpha) / ld), ld > 0
    type: atan2
    inputs: {y: lateral, x: lookahead_distance}
    format: angle

  - name: steer                # the thesis' +-30 deg steering limit
    type: saturate
    inputs: {in: steer_angle}
    limit: 30 deg

  - name: speed_setpoint
    type: constant
    value: 5.0
    format: control

  - name: speed_error
    type: sub
    inputs: {a: speed_setpoint, b: velocity}
    format: control
    overflow: saturate

  - name: speed_ctl            # the thesis' PI gains as a PID with clamping anti-windup
    type: pid
    inputs: {in: speed_error}
    format: control
    kp: 0.15
    ki: 0.002
    lower: -1.0
    upper: 1.0
    anti_windup: clamping
