# designs/rc_truck.yaml, the thesis' controller (Murthy, USF), with the truck's I/O for the autopilot top: a steering
# servo, an ESC, an RC receiver with a MANUAL/AUTO switch, a wheel encoder and the companion computer's link. The
# controller itself is unchanged (tests check that the rest is identical); docs/design-format.md, "Vehicle".
ugvhdl: 1                      # design schema version
name: rc_truck_autopilot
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

vehicle:                       # the truck's I/O (docs/design-format.md, "Vehicle"): typical 1/10-scale values
  tick: 1 us                   # RC pulses are specified in whole microseconds (ArduPilot's SERVOn_/RCn_ values too)
  steering:                    # a standard analog RC servo
    period: 20 ms              # 50 Hz frames, what every analog servo accepts
    min: 1.0 ms                # the RC convention 1.0 / 1.5 / 2.0 ms for full left / centre / full right
    centre: 1.5 ms
    max: 2.0 ms
    reversed: false            # set true if +30 deg steers the wrong way on the truck
  throttle:                    # a car ESC with reverse: neutral in the middle of its range
    type: esc
    period: 20 ms              # 50 Hz, as the receiver sends it (ESCs also take faster frames)
    min: 1.0 ms                # full reverse (brake) / neutral / full forward, the RC convention
    neutral: 1.5 ms
    max: 2.0 ms
    # The plant's motor voltage is an effective, wheel-referred value (designs/rc_truck.yaml): the PI controller
    # cruises at 5 m/s with 0.76 V. With full scale at 1 V the cruise uses 76 % of the forward range; on a real
    # truck this is re-identified against its 7.4 V (2S LiPo) motor.
    full_scale: 1.0 V
    # A brushed motor on an H-bridge driver instead of the ESC (docs/boards.md, "The autopilot top"), in place of
    # the ESC's keys above; full_scale stays as it is (the plant's effective motor voltage at full duty):
    #   type: h_bridge
    #   frequency: 20 kHz        # above hearing; the usual PWM rate of small DC motor drivers
    #   steps: 64                # 64 steps of 9 cycles at the iCEBreaker's 12 MHz: 20.8 kHz (256 steps are 17 % off)
    #   min: 1.0 ms              # the pilot's stick in MANUAL: full reverse / stop / full forward, the RC convention
    #   neutral: 1.5 ms
    #   max: 2.0 ms
  receiver:                    # a 3-channel 2.4 GHz car receiver
    steering: 1                # the car radios' convention: channel 1 steering, channel 2 throttle
    throttle: 2
    mode: 3                    # the third channel's two-position switch: 1.0 ms MANUAL, 2.0 ms AUTO
    pulse_min: 0.8 ms          # pulses outside 0.8 .. 2.2 ms are glitches (the span RC receivers stay within)
    pulse_max: 2.2 ms
    manual_below: 1.3 ms       # the 0.4 ms between the thresholds is the switch's hysteresis
    auto_above: 1.7 ms
    lost_after: 100 ms         # five missed 50 Hz frames: a silent receiver is lost, the truck holds
  encoder:                     # a 16-slot optical disc on a rear wheel hub, read in quadrature
    counts_per_rev: 64         # 16 slots x 4 edges: 102 counts per 0.1 s sample at 5 m/s, 0.05 m/s a count
    type: quadrature
    max_wheel_speed: 400 rad/s # 20 m/s on the 5 cm tyre, beyond a fast 1/10 truck's top speed
    counter_bits: 16           # 407 counts a sample at 400 rad/s: far inside +-32767
  link:                        # the companion computer (position, heading, speed frames of the HIL link)
    baud: 115200 baud          # the HIL link's default rate
    stale_after: 0.3 s         # three sample periods: two frames of a 10 Hz companion may be lost
  failsafe:
    action: hold               # throttle neutral, steering centred
    until: manual              # as ArduPilot Rover: after a failsafe the pilot must switch to MANUAL to resume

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

  - name: heading_ctl          # proportional heading controller, equation 4.10, saturated at +-30 degrees
    type: p_controller
    inputs: {in: heading_wrap}
    format: angle
    kp: 1.0
    limit: 30 deg

  - name: speed_setpoint       # cruise speed: not stated in the thesis, chosen for figures 15 and 17
    type: constant
    format: control
    value: 5.0                 # m/s
  - name: speed_error
    type: sub
    inputs: {a: speed_setpoint, b: velocity}
    format: control
    overflow: saturate
  - name: speed_ctl            # PI velocity controller, equation 6.2 with trapezoidal integration
    type: pi_controller
    inputs: {in: speed_error}
    format: control
    kp: 0.15
    ki: 0.002                  # per sample
    integration: trapezoidal
