#!/usr/bin/env bash
# Issue 10 lever ablation on the bandai2 test list (101 clips), each lever added in turn, then the
# heading choice against a low_pass reference (docs/benchmarks.md). About 10 min on 2 cores.
#   bash benchmarks/ik_levers.sh      # tables printed; JSON in out/ik_levers*.json
set -eu
if [ ! -d ../shared/data/human/bandai2 ]; then echo "skipped: ../shared/data/human/bandai2 not found"; exit 0; fi
cd "$(dirname "$0")/.."
OLD="arm_tasks: world, head_target: chain, offline_velocity: causal, weights: {left_wrist: 0, right_wrist: 0, left_hand: 10, right_hand: 10, hand_orientation: 0}"
A1="head_target: chain, offline_velocity: causal, weights: {left_wrist: 0, right_wrist: 0, left_hand: 10, right_hand: 10, hand_orientation: 0}"
A2="head_target: chain, offline_velocity: causal, weights: {hand_orientation: 0}"
A3="offline_velocity: causal, weights: {hand_orientation: 0}"
A4="offline_velocity: causal"
mkdir -p out
.venv/bin/retargetkit eval examples/gan/eval.yaml --set "retargeters=[{type: mink, name: 0_old, $OLD}, {type: mink, name: 1_shoulder, $A1}, {type: mink, name: 2_wrists, $A2}, {type: mink, name: 3_limbhead, $A3}, {type: mink, name: 4_orient, $A4}, {type: mink, name: 5_nearest}, {type: placo, name: 5_placo}, {type: mink, name: 5_no_orient, weights: {hand_orientation: 0}}]" --out out/ik_levers.json > out/ik_levers.txt 2>&1
.venv/bin/retargetkit eval examples/gan/eval.yaml --set human.heading=low_pass --set "retargeters=[{type: mink, name: 0_old, $OLD}, {type: mink, name: per_frame}, {type: mink, name: low_pass, heading: low_pass}]" --out out/ik_levers_lpref.json > out/ik_levers_lpref.txt 2>&1
cat out/ik_levers.txt out/ik_levers_lpref.txt
