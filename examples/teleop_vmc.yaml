# Live teleoperation from a VMC protocol sender (VirtualMotionCapture, VSeeFace, a VRM app, or
# `retargetkit vmc-replay`) onto Torobo with mink, at 25 Hz. See docs/vmc.md.
#
#   retargetkit teleop examples/teleop_vmc.yaml
#   retargetkit vmc-replay retargetkit/data/demo.bvh --to 127.0.0.1:39539 --loop   # no sender? replay a file
#
# VMC is unauthenticated UDP: keep bind on loopback, or list the sender machines in allow.
source: {type: vmc, bind: 127.0.0.1, port: 39539, allow: [127.0.0.1], timeout: 60}
robot: torobo
retargeters: [{type: mink}]
safety: {watchdog_s: 0.25, hold_s: 1.0, home_speed: 0.3}
teleop: {rate: 25}
sinks:
  - {type: files, dir: out/teleop_vmc}
