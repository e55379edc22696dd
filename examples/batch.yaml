# A pipeline for `retargetkit batch` (docs/batch.md): source.path is replaced by each clip and the sinks by a
# files sink writing to OUT/<clip stem>/. Run:
#   retargetkit batch examples/batch.yaml --inputs ../shared/data/human/bandai2 --out out/bandai2 --workers 2
source: {type: bvh, path: retargetkit/data/demo.bvh}
robot: torobo
retargeters: [{type: mink}]
