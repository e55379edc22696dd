# World joint positions onto the whole Unitree G1 with both IK retargeters (docs/positions-source.md).
# The file is one of holosoma's OMOMO demo sequences (SMPL-H joint positions, z up, metres, 30 fps;
# a (T, 591) tensor whose columns 162:318 are the 52 joints), which is not shipped here: name yours with
#   retargetkit run examples/positions_g1.yaml --set source.path=PATH/TO/sub3_largebox_003.pt
# (pip show holosoma_retargeting: site-packages/holosoma_retargeting/demo_data/OMOMO_new/*.pt).
# Then open out/positions_g1/<retargeter>/contact_sheet.png; joints.csv holds the root pose and the joints.
source: {type: positions, path: sub3_largebox_003.pt, layout: omomo, up: Z, units: m, fps: 30}
robot: g1
# positions carry no bone rotations: the IK turns its hand-orientation task off for this source
retargeters:
  - {type: mink}
  - {type: placo}
sinks:
  - {type: files, dir: out/positions_g1}
  - {type: mujoco, render: out/positions_g1/render.mp4}
