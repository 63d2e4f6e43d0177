# The bearing from the truck to its waypoint: the vector to the waypoint, exact (s13.4 for s12.4 positions), and
# its angle by a CORDIC atan2 in vectoring mode, in the format 'fmt' (a format or the name of one of the
# design's formats). A subsystem of designs/rc_truck_expr.yaml.
ugvhdl: 1
subsystem: bearing
params:
  fmt:                         # the format of the bearing; every instance gives it
  iterations: 16               # CORDIC iterations
  width: 24                    # the width of the CORDIC's x/y datapath
inputs: [xs, ys, x, y]         # the waypoint and the position
outputs:
  out: angle
blocks:
  - name: to_waypoint
    type: expr
    inputs: {xs: xs, ys: ys, px: x, py: y}
    outputs: {dx: , dy: }
    do: |
      dx = xs - px
      dy = ys - py

  - name: angle
    type: atan2
    inputs: {y: to_waypoint.dy, x: to_waypoint.dx}
    format: $fmt
    iterations: $iterations
    width: $width
