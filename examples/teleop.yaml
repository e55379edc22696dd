# Live teleoperation with Sony mocopi (or `retargetkit mocopi-replay` of a file):
#   retargetkit teleop examples/teleop.yaml
#   retargetkit mocopi-replay retargetkit/data/demo.bvh --to 127.0.0.1:12351 --loop   # in another terminal
# Point the mocopi app at this PC's address and add the phone's address to `allow`.
source: {type: mocopi, bind: 127.0.0.1, port: 12351, allow: [127.0.0.1]}
robot: torobo
retargeters: [{type: mink}]
safety: {margin: 0.02, watchdog_s: 0.25, hold_s: 1.0, home_speed: 0.3}
teleop: {rate: 25}
sinks:
  - {type: files, dir: out/teleop}       # joints.csv: the commands as sent, with send times
  - {type: mujoco}                        # live simulation (add viewer: true on a desktop)
  # - {type: udp, to: 192.168.0.10:15000}  # JSON commands for the robot controller
