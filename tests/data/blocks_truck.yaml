# rc_truck with the speed loop of the signal, state and controller blocks (issue 13).
# The RC-truck controller of the thesis (Murthy, USF): mission planner, proportional heading controller and
# PI velocity controller, at the word lengths chosen in chapter 6.5.
ugvhdl: 1                      # design schema version
name: blocks_truck
description: >
  Waypoint mission planner, P heading controller (Kp 1, steering limited to +-30 deg) and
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
  # Mission planner (figure 13 with equation 6.1): waypoint ROM, the waypoint index as its state register,
  # the squared distance compared with threshold^2; holds the last waypoint once reached.
  - name: planner
    type: mission_planner
    inputs: {x: x, y: y}
    format: position
    threshold: 1.0             # m: the next waypoint is taken when the distance is below 1 m

  - name: dx
    type: sub
    inputs: {a: planner.x_sp, b: x}
  - name: dy
    type: sub
    inputs: {a: planner.y_sp, b: y}

  - name: bearing              # direction to the waypoint, atan2 by a CORDIC in vectoring mode
    type: atan2
    inputs: {y: dy, x: dx}
    format: angle
    iterations: 16
    width: 24                  # internal x/y width of the CORDIC datapath

  - name: heading_error
    type: sub
    inputs: {a: bearing, b: heading}
  - name: heading_wrap         # heading error wrapped to (-pi, pi]
    type: wrap_angle
    inputs: {in: heading_error}
    format: angle

  - name: heading_ctl_now          # proportional heading controller, equation 4.10, saturated at +-30 degrees
    type: p_controller
    inputs: {in: heading_wrap}
    format: angle
    kp: 1.0
    limit: 30 deg

  - name: heading_ctl          # the steering command one sample late (z^-1)
    type: delay
    inputs: {in: heading_ctl_now}
    samples: 1

  # The speed set point: 5 m/s, 2 m/s while the heading error exceeds 0.6 rad, ramped up from 0 at 0.5 m/s^2.
  - name: heading_error_size
    type: abs
    inputs: {in: heading_wrap}
  - name: turn_threshold
    type: constant
    format: angle
    value: 0.6
  - name: turning
    type: compare
    inputs: {a: heading_error_size, b: turn_threshold}
    op: gt
  - name: slow
    type: constant
    format: control
    value: 2.0
  - name: cruise
    type: constant
    format: control
    value: 5.0
  - name: chosen_speed
    type: switch
    inputs: {cond: turning, a: slow, b: cruise}
  - name: ramp
    type: integrator
    inputs: {in: cruise}
    format: control
    gain: 0.1 /s               # 0.5 m/s per second from the 5 m/s input
    upper: 5.0
  - name: speed_setpoint
    type: minmax
    inputs: {a: ramp, b: chosen_speed}
    function: min

  - name: velocity_filter      # first-order low-pass, 1/(0.2 s + 1), by Tustin at the sample period
    type: discrete_tf
    inputs: {in: velocity}
    format: control
    num: [1.0]
    den: [0.2, 1.0]
    domain: s
    method: tustin
  - name: speed_error
    type: sub
    inputs: {a: speed_setpoint, b: velocity_filter}
    format: control
    overflow: saturate
  - name: speed_ctl            # PID with a filtered derivative, its output limited, anti-windup by clamping
    type: pid
    inputs: {in: speed_error}
    format: control
    kp: 0.15
    ki: 0.002
    kd: 0.005 s                # 0.05 per sample
    tf: 0.2
    lower: -12.0
    upper: 12.0
    anti_windup: clamping
