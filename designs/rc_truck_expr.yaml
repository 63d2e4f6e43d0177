# The RC-truck controller of the thesis (Murthy, USF), as rc_truck.yaml, with its arithmetic written as expr
# blocks: the subtractions, the angle wrap, the P heading controller with its saturation and the PI velocity
# controller. Only the mission planner and the CORDIC atan2 stay library blocks. The bearing to the waypoint is
# the subsystem of designs/lib/bearing.yaml, instantiated as 'bearing' (its blocks are bearing.to_waypoint and
# bearing.angle). Its bit-true traces are the same as rc_truck.yaml's on both missions (tests/test_expr.py): the
# expressions mean what the blocks mean.
ugvhdl: 1                      # design schema version
name: rc_truck_expr
description: >
  The thesis controller written with expr blocks. Waypoint mission planner, P heading controller (Kp 1, steering limited to +-30 deg) and
  PI velocity controller (Kp 0.15, Ki 0.002, trapezoidal integration) for a 1/10-scale RC truck.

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
  motor_voltage: {from: speed_ctl, format: control}

blocks:
  - name: planner              # waypoint ROM and index register (figure 13, equation 6.1)
    type: mission_planner
    inputs: {x: x, y: y}
    format: position
    threshold: 1.0

  - name: bearing              # the bearing to the waypoint, by a CORDIC atan2 (a subsystem of lib/bearing.yaml)
    use: lib/bearing.yaml
    inputs: {xs: planner.x_sp, ys: planner.y_sp, x: x, y: y}
    params: {fmt: angle, iterations: 16, width: 24}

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
