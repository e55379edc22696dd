# The whole body: a real walk (Bandai Namco dataset-2, in ../shared next to the repository) onto the
# whole Unitree G1 (floating base, 29 hinges) with both IK retargeters (docs/whole-body.md).
# Run:  retargetkit run examples/walk_g1.yaml
# Then open out/walk_g1/<retargeter>/contact_sheet.png; joints.csv holds the root pose and the joints.
source: {type: bvh, path: ../shared/data/human/bandai2/dataset-2_walk_active_001.bvh}
robot: g1
retargeters:
  - {type: mink}
  - {type: placo}
sinks:
  - {type: files, dir: out/walk_g1}
  - {type: mujoco, render: out/walk_g1/render.mp4}
