# A test design for the math blocks (sin_cos, sqrt, divide, lookup, matvec) in the loop of the thesis' truck:
# rc_truck with the heading error taken through sine and cosine and back (atan2), and the speed loop given a
# feed-forward from a lookup of velocity / set point and a sqrt(velocity) term mixed into its error by a matvec.
ugvhdl: 1                      # design schema version
name: math_blocks
description: The math blocks in the loop of the thesis' truck (a test design).

clock_hz: 100_000_000          # chapter 3.3: XUP board and autopilot both run at 100 MHz
sample_period: 0.1             # chapter 6.3: "the sampling time of the input port, 0.1 sec"
time_limit: 400.0              # seconds of simulated time before a mission is given up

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

formats:                       # chapter 6.5
  position: s12.4              # X/Y: 4 fractional bits (1/16 m), 7 integer bits for +-128 m, and a sign
  control: s32.16              # velocity input and the controller path: 32 bits, 16 fractional
  angle: s32.16                # heading, bearing and steering in radians, on the controller path

inputs:                        # gateways in: plant signals quantised into their formats
  x: {format: position}
  y: {format: position}
  heading: {format: angle}     # the sensed heading is wrapped to (-pi, pi] before it is quantised
  velocity: {format: control}

outputs:                       # gateways out
  steering: {from: heading_ctl, format: angle}
  motor_voltage: {from: voltage, format: control}

blocks:
  - name: planner
    type: mission_planner
    inputs: {x: x, y: y}
    format: position
    threshold: 1.0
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
  - name: heading_error
    type: sub
    inputs: {a: bearing, b: heading}
  - name: error_sc             # the heading error as a unit vector: no wrap needed
    type: sin_cos
    inputs: {in: heading_error}
    format: s18.16
    iterations: 16
    width: 24
  - name: error_angle          # and back: the wrapped heading error
    type: atan2
    inputs: {y: error_sc.sin, x: error_sc.cos}
    format: angle
  - name: heading_ctl
    type: p_controller
    inputs: {in: error_angle}
    format: angle
    kp: 1.0
    limit: 30 deg

  - name: speed_setpoint
    type: constant
    format: control
    value: 5.0
  - name: speed_error
    type: sub
    inputs: {a: speed_setpoint, b: velocity}
    format: control
    overflow: saturate
  - name: root_v               # sqrt(|v|) (0 while reversing)
    type: sqrt
    inputs: {in: velocity}
    format: u16.8
    iterations: 12
  - name: mix                  # the speed error, less a little of sqrt(v)
    type: matvec
    inputs: {in0: speed_error, in1: root_v}
    matrix: [[1.0, -0.05]]
    format: control
    overflow: saturate
  - name: speed_ctl
    type: pi_controller
    inputs: {in: mix.out0}
    format: control
    kp: 0.15
    ki: 0.002
  - name: ratio                # v / v_set
    type: divide
    inputs: {a: velocity, b: speed_setpoint}
    format: s16.8
    iterations: 15
  - name: feed_forward         # more voltage while the truck is slow, none at the set point
    type: lookup
    inputs: {in: ratio}
    format: control
    formula: "0.5 * (1 - x) ** 2"
    range: [0, 2]
    segments: 16
  - name: voltage
    type: add
    inputs: {a: speed_ctl, b: feed_forward}
    format: control
    overflow: saturate
