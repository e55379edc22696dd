<!-- Torobo upper body (Tokyo Robotics), retargetkit's own primitive-geometry MJCF.

  Kinematics (body pos/quat, hinge axes, joint ranges), inertials and actuator gains follow the
  Torobo model of MuJoCo Menagerie (torobo/torobo.xml, BSD-3-Clause, Tokyo Robotics / DeepMind),
  as transcribed in the project's reference figures. Meshes are replaced by capsules, boxes,
  spheres and cylinders of roughly the link sizes; the mobile base is fixed (no wheels, no base
  joints) and the finger joints are dropped (the finger-base and thumb bodies are kept, fixed).
  Every body has at most one joint; all joints are hinges about their body's +z.
-->
<mujoco model="torobo">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <visual>
    <quality shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <default>
    <joint axis="0 0 1" armature="0.1"/>
    <position kp="10000" kv="1000"/>
    <geom contype="1" conaffinity="1" group="0"/>
    <default class="head">
      <position kp="100" kv="10" forcerange="-6 6"/>
      <geom rgba="0.92 0.9 0.86 1"/>
    </default>
    <default class="base">
      <geom rgba="0.3 0.3 0.33 1"/>
    </default>
    <default class="torso">
      <geom rgba="0.25 0.42 0.72 1"/>
    </default>
    <default class="left_arm">
      <geom rgba="0.82 0.32 0.28 1"/>
    </default>
    <default class="right_arm">
      <geom rgba="0.28 0.66 0.38 1"/>
    </default>
    <default class="left_hand">
      <geom rgba="0.55 0.2 0.18 1"/>
    </default>
    <default class="right_hand">
      <geom rgba="0.17 0.42 0.24 1"/>
    </default>
    <default class="finger">
      <geom contype="0" conaffinity="0" group="1" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="eye">
      <geom contype="0" conaffinity="0" group="1" rgba="0.05 0.05 0.05 1"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.82" rgb2="0.7 0.7 0.7" width="256" height="256"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.88" rgb2="0.95 0.96 0.98" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>

  <worldbody>
    <geom name="floor" type="plane" size="4 4 0.05" material="grid" contype="0" conaffinity="0"/>
    <light name="key" pos="1.5 1.0 3.5" dir="-0.35 -0.25 -1" directional="true" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <camera name="front" mode="fixed" pos="2.3 1.5 1.4" xyaxes="-0.5463 0.8376 0  -0.1559 -0.1016 0.9825" fovy="50"/>
    <body name="base_link" pos="0 0 0" quat="1 0 0 0">
      <inertial pos="-0.0231104 0.00158473 0.188355" quat="-0.0157449 0.686078 -0.018153 0.727131" mass="56.049" diaginertia="1.87057 1.70163 1.51139"/>
      <geom class="base" type="box" pos="0 0 0.17" size="0.28 0.24 0.15"/>
      <geom class="base" type="cylinder" pos="0 0 0.37" size="0.1 0.05"/>
      <body name="torso/link_1" pos="0 0 0.425" quat="0.5 -0.5 -0.5 -0.5">
        <inertial pos="0.213191 -0.019853 -0.001309" quat="0.00960405 0.690592 -0.00415758 0.723169" mass="11.5246" diaginertia="0.313471 0.30707 0.0289366"/>
        <joint name="torso/joint_1" range="-0.959931 0.610865"/>
        <geom class="torso" type="cylinder" pos="0 0 0" size="0.09 0.1"/>
        <geom class="torso" type="capsule" fromto="0.075 0 0  0.375 0 0" size="0.075"/>
        <body name="torso/link_2" pos="0.45 0 0" quat="0.707107 0 0 0.707107">
          <inertial pos="1e-05 -0.039264 0.007875" quat="0.647558 0.762016 0.000151212 0.000100433" mass="2.8715" diaginertia="0.0121864 0.0119528 0.00777284"/>
          <joint name="torso/joint_2" range="-0.523599 2.18166"/>
          <geom class="torso" type="cylinder" pos="0 0 0" size="0.08 0.09"/>
          <body name="torso/link_3" pos="0 0 0" quat="0.707107 0.707107 0 0">
            <inertial pos="-0.0127522 0.00183622 0.30238" quat="0.999869 0.00116029 0.0160629 0.00154784" mass="10.0047" diaginertia="0.166033 0.150799 0.0601367"/>
            <joint name="torso/joint_3" range="-2.0944 2.0944"/>
            <geom class="torso" type="box" pos="0 0 0.29" size="0.12 0.13 0.14"/>
            <geom class="torso" type="capsule" fromto="0 0 0.085  0 0 0.155" size="0.085"/>
            <body name="left_arm/link_1" pos="0 0.22035 0.418519" quat="0.392847 0.587938 0.587938 -0.392847">
              <inertial pos="0.007282 -0.002236 0.061573" quat="0.706031 -0.0605284 -0.0482315 0.703939" mass="2.34532" diaginertia="0.00996609 0.00950611 0.0029046"/>
              <joint name="left_arm/joint_1" range="-1.22173 4.18879"/>
              <geom class="left_arm" type="cylinder" pos="0 0 -0.015" size="0.055 0.035"/>
              <body name="left_arm/link_2" pos="0.02 0 0" quat="0.587938 0.587938 0.392847 -0.392847">
                <inertial pos="0.001632 0.064705 0.003689" quat="0.740303 0.672149 -0.00176482 0.0127677" mass="1.92983" diaginertia="0.0070432 0.00669025 0.00256541"/>
                <joint name="left_arm/joint_2" range="-1.91986 0"/>
                <geom class="left_arm" type="sphere" pos="0 0 0" size="0.052"/>
                <geom class="left_arm" type="capsule" fromto="0 0.05 0  0 0.245 0" size="0.048"/>
                <body name="left_arm/link_3" pos="0 0.3 0" quat="0.5 0.5 0.5 -0.5">
                  <inertial pos="0.006987 -0.002219 0.07002" quat="0.998294 -0.0116747 -0.0549101 0.0160829" mass="2.41136" diaginertia="0.0121108 0.0120041 0.00296219"/>
                  <joint name="left_arm/joint_3" range="-2.0944 2.0944"/>
                  <geom class="left_arm" type="sphere" pos="0.01 0 0" size="0.05"/>
                  <body name="left_arm/link_4" pos="0.02 0 0" quat="0.707107 0.707107 0 0">
                    <inertial pos="-0.011045 -0.047406 0.003626" quat="0.673288 0.732855 -0.0679342 -0.0706561" mass="1.16816" diaginertia="0.0040733 0.00384647 0.001413"/>
                    <joint name="left_arm/joint_4" range="-0.0872665 2.35619"/>
                    <geom class="left_arm" type="cylinder" pos="0 0 0" size="0.045 0.045"/>
                    <geom class="left_arm" type="capsule" fromto="-0.008 -0.045 0  -0.017 -0.145 0" size="0.043"/>
                    <body name="left_arm/link_5" pos="-0.02 -0.3 0" quat="0.5 -0.5 -0.5 -0.5">
                      <inertial pos="-3e-06 0.011867 0.099758" quat="0.990044 0.140741 -0.00033647 -0.00199369" mass="1.13531" diaginertia="0.00300474 0.00292652 0.000794792"/>
                      <joint name="left_arm/joint_5" range="-1.5708 1.5708"/>
                      <geom class="left_arm" type="capsule" fromto="0 0 0.125  0 0 0.025" size="0.038"/>
                      <body name="left_arm/link_6" pos="0 0 0" quat="0.5 0.5 0.5 -0.5">
                        <inertial pos="1.5e-05 0.002262 -0.003468" quat="0.997384 -0.0720286 0.000853523 0.00598791" mass="0.737707" diaginertia="0.000683267 0.000624344 0.000429623"/>
                        <joint name="left_arm/joint_6" range="-1.5708 1.5708"/>
                        <geom class="left_arm" type="cylinder" pos="0 0.014 0" size="0.032 0.035"/>
                        <body name="left_arm/link_7" pos="0 0.048 0.01" quat="0.707107 0.707107 0 0">
                          <inertial pos="0.0859563 -0.00499509 0.0282954" quat="0.175962 0.574633 0.0859168 0.79464" mass="1.29577" diaginertia="0.0049482 0.00472867 0.00170521"/>
                          <joint name="left_arm/joint_7" range="-0.349066 1.5708"/>
                          <geom class="left_hand" type="cylinder" pos="0.015 0 0" quat="0.707107 0 0.707107 0" size="0.038 0.015"/>
                          <geom class="left_hand" type="box" pos="0.09 -0.01 0.012" size="0.06 0.045 0.02"/>
                          <body name="left_hand/first_finger_base_link" pos="0.153 -0.04 0.012" quat="-1 0 0 0">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.06 0 0" size="0.01"/>
                          </body>
                          <body name="left_hand/second_finger_base_link" pos="0.157 -0.01 0.012" quat="-1 0 0 0">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.06 0 0" size="0.01"/>
                          </body>
                          <body name="left_hand/third_finger_base_link" pos="0.153 0.02 0.012" quat="-1 0 0 0">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.06 0 0" size="0.01"/>
                          </body>
                          <body name="left_hand_thumb/link_1" pos="0.105 -0.04 0.012" quat="-0.50865 0.491198 -0.50865 0.491198">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.05 0 0" size="0.011"/>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_arm/link_1" pos="0 -0.22035 0.418519" quat="0.587938 0.392847 0.392847 -0.587938">
              <inertial pos="0.007282 0.002236 -0.061573" quat="0.703939 0.0482315 0.0605284 0.706031" mass="2.34532" diaginertia="0.00996609 0.00950611 0.0029046"/>
              <joint name="right_arm/joint_1" range="-1.22173 4.18879"/>
              <geom class="right_arm" type="cylinder" pos="0 0 -0.015" size="0.055 0.035"/>
              <body name="right_arm/link_2" pos="0.02 0 0" quat="0.587938 -0.587938 -0.392847 -0.392847">
                <inertial pos="0.001632 0.064705 0.003689" quat="0.740303 0.672149 -0.00176482 0.0127677" mass="1.92983" diaginertia="0.0070432 0.00669025 0.00256541"/>
                <joint name="right_arm/joint_2" range="-1.91986 0"/>
                <geom class="right_arm" type="sphere" pos="0 0 0" size="0.052"/>
                <geom class="right_arm" type="capsule" fromto="0 0.05 0  0 0.245 0" size="0.048"/>
                <body name="right_arm/link_3" pos="0 0.3 0" quat="0.5 -0.5 -0.5 -0.5">
                  <inertial pos="0.006987 0.002219 -0.07002" quat="0.998294 -0.0116747 0.0549101 -0.0160829" mass="2.41136" diaginertia="0.0121108 0.0120041 0.00296219"/>
                  <joint name="right_arm/joint_3" range="-2.0944 2.0944"/>
                  <geom class="right_arm" type="sphere" pos="0.01 0 0" size="0.05"/>
                  <body name="right_arm/link_4" pos="0.02 0 0" quat="0.707107 -0.707107 0 0">
                    <inertial pos="-0.011045 -0.047406 0.003626" quat="0.673288 0.732855 -0.0679342 -0.0706561" mass="1.16816" diaginertia="0.0040733 0.00384647 0.001413"/>
                    <joint name="right_arm/joint_4" range="-0.0872665 2.35619"/>
                    <geom class="right_arm" type="cylinder" pos="0 0 0" size="0.045 0.045"/>
                    <geom class="right_arm" type="capsule" fromto="-0.008 -0.045 0  -0.017 -0.145 0" size="0.043"/>
                    <body name="right_arm/link_5" pos="-0.02 -0.3 0" quat="0.5 0.5 0.5 -0.5">
                      <inertial pos="3e-06 0.011867 -0.099758" quat="0.990044 -0.140741 -0.00033647 0.00199369" mass="1.13531" diaginertia="0.00300474 0.00292652 0.000794792"/>
                      <joint name="right_arm/joint_5" range="-1.5708 1.5708"/>
                      <geom class="right_arm" type="capsule" fromto="0 0 -0.125  0 0 -0.025" size="0.038"/>
                      <body name="right_arm/link_6" pos="0 0 0" quat="0.5 -0.5 -0.5 -0.5">
                        <inertial pos="1.5e-05 -0.002262 0.003468" quat="0.997384 -0.0720286 -0.000853523 -0.00598791" mass="0.737707" diaginertia="0.000683267 0.000624344 0.000429623"/>
                        <joint name="right_arm/joint_6" range="-1.5708 1.5708"/>
                        <geom class="right_arm" type="cylinder" pos="0 0.014 0" size="0.032 0.035"/>
                        <body name="right_arm/link_7" pos="0 0.048 -0.01" quat="0.707107 -0.707107 0 0">
                          <inertial pos="0.0859562 -0.00500099 -0.0282955" quat="-0.0859549 0.794654 -0.175903 0.574627" mass="1.29577" diaginertia="0.0049481 0.00472861 0.00170517"/>
                          <joint name="right_arm/joint_7" range="-0.349066 1.5708"/>
                          <geom class="right_hand" type="cylinder" pos="0.015 0 0" quat="0.707107 0 0.707107 0" size="0.038 0.015"/>
                          <geom class="right_hand" type="box" pos="0.09 -0.01 -0.012" size="0.06 0.045 0.02"/>
                          <body name="right_hand/first_finger_base_link" pos="0.153 -0.04 -0.012" quat="1 0 0 0">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.06 0 0" size="0.01"/>
                          </body>
                          <body name="right_hand/second_finger_base_link" pos="0.157 -0.01 -0.012" quat="1 0 0 0">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.06 0 0" size="0.01"/>
                          </body>
                          <body name="right_hand/third_finger_base_link" pos="0.153 0.02 -0.012" quat="1 0 0 0">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.06 0 0" size="0.01"/>
                          </body>
                          <body name="right_hand_thumb/link_1" pos="0.105 -0.04 -0.012" quat="0.50865 0.491198 -0.50865 -0.491198">
                            <geom class="finger" type="capsule" fromto="0 0 0  0.05 0 0" size="0.011"/>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="head/link_1" pos="0 0 0.53" quat="1 0 0 0">
              <inertial pos="-0.012467 -0.004271 -0.021697" quat="0.683565 -0.0689821 -0.121402 0.716409" mass="0.581793" diaginertia="0.00103142 0.000928712 0.000277733"/>
              <joint name="head/joint_1" range="-2.96706 2.96706"/>
              <geom class="head" type="capsule" fromto="0 0 -0.095  0 0 -0.015" size="0.04"/>
              <body name="head/link_2" pos="-0.02 0 0" quat="0.5 -0.5 -0.5 -0.5">
                <inertial pos="0.028956 -0.032951 0.000172" quat="0.661731 0.647513 0.279151 0.25478" mass="0.321723" diaginertia="0.000479673 0.000405915 0.000249251"/>
                <joint name="head/joint_2" range="-0.872665 1.0472"/>
                <geom class="head" type="cylinder" pos="0.02 0 0" size="0.03 0.05"/>
                <body name="head/link_3" pos="0.041 0 0" quat="0.707107 -0.707107 0 0">
                  <inertial pos="0.097293 0.000224 0.034755" quat="0.981108 0.000352451 0.193328 -0.00720088" mass="1.38491" diaginertia="0.00840426 0.00768934 0.00440097"/>
                  <joint name="head/joint_3" range="-0.872665 0.872665"/>
                  <geom class="head" type="box" pos="0.1 0 0.03" size="0.09 0.085 0.1"/>
                  <geom class="eye" type="sphere" pos="0.124 -0.04 0.145" size="0.018"/>
                  <geom class="eye" type="sphere" pos="0.124 0.04 0.145" size="0.018"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="left_arm/link_5" body2="left_arm/link_7"/>
    <exclude body1="right_arm/link_5" body2="right_arm/link_7"/>
    <exclude body1="torso/link_1" body2="torso/link_3"/>
    <exclude body1="head/link_1" body2="head/link_3"/>
    <!-- adjacent bodies whose primitive geoms overlap at rest (the base is welded to the world,
         so the parent-child filter does not cover base_link / torso/link_1) -->
    <exclude body1="base_link" body2="torso/link_1"/>
    <exclude body1="left_arm/link_2" body2="left_arm/link_4"/>
    <exclude body1="left_arm/link_4" body2="left_arm/link_6"/>
    <exclude body1="right_arm/link_2" body2="right_arm/link_4"/>
    <exclude body1="right_arm/link_4" body2="right_arm/link_6"/>
  </contact>

  <actuator>
    <position name="torso/joint_1" joint="torso/joint_1" ctrlrange="-0.959931 0.610865" forcerange="-400 400"/>
    <position name="torso/joint_2" joint="torso/joint_2" ctrlrange="-0.523599 2.18166" forcerange="-250 250"/>
    <position name="torso/joint_3" joint="torso/joint_3" ctrlrange="-2.0944 2.0944" forcerange="-300 300"/>
    <position name="left_arm/joint_1" joint="left_arm/joint_1" ctrlrange="-1.22173 4.18879" forcerange="-135 135"/>
    <position name="left_arm/joint_2" joint="left_arm/joint_2" ctrlrange="-1.91986 0" forcerange="-75 75"/>
    <position name="left_arm/joint_3" joint="left_arm/joint_3" ctrlrange="-2.0944 2.0944" forcerange="-75 75"/>
    <position name="left_arm/joint_4" joint="left_arm/joint_4" ctrlrange="-0.0872665 2.35619" forcerange="-75 75"/>
    <position name="left_arm/joint_5" joint="left_arm/joint_5" ctrlrange="-1.5708 1.5708" forcerange="-30 30"/>
    <position name="left_arm/joint_6" joint="left_arm/joint_6" ctrlrange="-1.5708 1.5708" forcerange="-30 30"/>
    <position name="left_arm/joint_7" joint="left_arm/joint_7" ctrlrange="-0.349066 1.5708" forcerange="-30 30"/>
    <position name="right_arm/joint_1" joint="right_arm/joint_1" ctrlrange="-1.22173 4.18879" forcerange="-135 135"/>
    <position name="right_arm/joint_2" joint="right_arm/joint_2" ctrlrange="-1.91986 0" forcerange="-75 75"/>
    <position name="right_arm/joint_3" joint="right_arm/joint_3" ctrlrange="-2.0944 2.0944" forcerange="-75 75"/>
    <position name="right_arm/joint_4" joint="right_arm/joint_4" ctrlrange="-0.0872665 2.35619" forcerange="-75 75"/>
    <position name="right_arm/joint_5" joint="right_arm/joint_5" ctrlrange="-1.5708 1.5708" forcerange="-30 30"/>
    <position name="right_arm/joint_6" joint="right_arm/joint_6" ctrlrange="-1.5708 1.5708" forcerange="-30 30"/>
    <position name="right_arm/joint_7" joint="right_arm/joint_7" ctrlrange="-0.349066 1.5708" forcerange="-30 30"/>
    <position class="head" name="head/joint_1" joint="head/joint_1" ctrlrange="-2.96706 2.96706"/>
    <position class="head" name="head/joint_2" joint="head/joint_2" ctrlrange="-0.872665 1.0472"/>
    <position class="head" name="head/joint_3" joint="head/joint_3" ctrlrange="-0.872665 0.872665"/>
  </actuator>
</mujoco>
