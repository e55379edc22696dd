<mujoco model="g1_mocap">
  <compiler angle="radian" meshdir="meshes"/>

  <option integrator="implicitfast"/>

  <statistic extent="0.8" center="1 0.7 1"/>

  <visual>
    <global azimuth="-140" elevation="-20" offwidth="2080" offheight="1170"/>
    <headlight diffuse="0.6 0.6 0.6" specular="0.9 0.9 0.9"/>
    <rgba haze="0.15 0.25 0.35 1"/>
  </visual>

  <default>
    <joint actuatorfrclimited="true"/>
    <general ctrlrange="-1 1" ctrllimited="true"/>
  </default>

  <asset>
    <texture type="skybox" colorspace="auto" builtin="gradient" rgb1="1 1 1" rgb2="1 1 1" width="800" height="4800"/>
    <texture type="2d" colorspace="auto" name="groundplane" builtin="checker" mark="edge" rgb1="1 1 1" rgb2="1 1 1" width="300" height="300"/>
    <texture type="skybox" colorspace="auto" builtin="gradient" rgb1="0.4 0.5 0.6" rgb2="0 0 0" width="100" height="600"/>
    <texture type="cube" colorspace="auto" name="texgeom" builtin="flat" mark="cross" rgb1="0.8 0.6 0.4" rgb2="0.8 0.6 0.4" markrgb="1 1 1" width="127" height="762"/>
    <texture type="2d" colorspace="auto" name="texplane" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.15 0.2" width="512" height="512"/>
    <material name="groundplane" texture="groundplane" texrepeat="5 5" texuniform="true"/>
    <material name="MatPlane" texture="texplane" texuniform="true" specular="0.1" shininess="0.01" reflectance="0.5"/>
    <material name="geom" texture="texgeom" texuniform="true"/>
  </asset>

  <worldbody>
    <geom name="floor" size="0 0 0.01" type="plane" conaffinity="0" priority="1" friction="0.6" material="groundplane"/>
    <light pos="-3 -3 5" dir="0.457496 0.457496 -0.762493" diffuse="0.5 0.5 0.5"/>
    <body name="pelvis" pos="0 0 0.793">
      <inertial pos="0 0 -0.07605" quat="1 0 -0.000399148 0" mass="3.813" diaginertia="0.010549 0.0093089 0.0079184"/>
      <geom size="0.0701505 0.0606246" pos="0 0.032226 -0.05135" quat="0.960993 0.276571 0 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
      <geom size="0.0701505 0.0606246" pos="0 -0.032226 -0.05135" quat="0.960993 -0.276571 0 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
      <site name="imu_in_pelvis" size="0.01" pos="0.04525 0 -0.08339"/>
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027">
        <inertial pos="0.002741 0.047791 -0.02606" quat="0.954862 0.293964 0.0302556 0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <geom size="0.0701505 0.0301335" pos="0 0.026 -0.0152325" quat="0.867612 0.497242 0 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 -0.001045 -0.087934" quat="0.977808 -1.97119e-05 0.205576 -0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <geom size="0.0701505 0.0633064" pos="0.0125005 0 -0.06206" quat="0.995066 0 -0.0992197 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 -0.010981 -0.15078" quat="0.600598 0.15832 0.223482 0.751181" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <geom size="0.0701505 0.0969288" pos="-0.0391365 0.00107445 -0.08867" quat="0.978467 0.00566444 0.206326 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
            <body name="left_knee_link" pos="-0.078273 0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 0.003964 -0.12074" quat="0.923418 -0.0327699 0.0158246 0.382067" mass="1.932" diaginertia="0.0113804 0.0112778 0.00146458"/>
              <geom size="0.0701505 0.150005" pos="0 -4.72225e-05 -0.150005" quat="1 -0.000157403 0 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
              <body name="left_ankle_pitch_link" pos="0 -9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <geom size="0.0701505 0.008779" pos="0 0 -0.008779" type="capsule" rgba="0.7 0.7 0.75 1"/>
                <body name="left_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="-0.000481092 0.728482 -0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <geom size="0.005" pos="-0.05 0.025 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <geom size="0.005" pos="-0.05 -0.025 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <geom size="0.005" pos="0.12 0.03 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <geom size="0.005" pos="0.12 -0.03 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <body name="left_toe_link" pos="0.1 0 -0.02"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="pelvis_contour_link"/>
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027">
        <inertial pos="0.002741 -0.047791 -0.02606" quat="0.954862 -0.293964 0.0302556 -0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212"/>
        <geom size="0.0701505 0.0301335" pos="0 -0.026 -0.0152325" quat="0.867612 -0.497242 0 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.996179 0 -0.0873386 0">
          <inertial pos="0.029812 0.001045 -0.087934" quat="0.977808 1.97119e-05 0.205576 0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755"/>
          <geom size="0.0701505 0.0633064" pos="0.0125005 0 -0.06206" quat="0.995066 0 -0.0992197 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412">
            <inertial pos="-0.057709 0.010981 -0.15078" quat="0.751181 0.223482 0.15832 0.600598" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139"/>
            <geom size="0.0701505 0.0969288" pos="-0.0391365 -0.00107445 -0.08867" quat="0.978467 -0.00566444 0.206326 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
            <body name="right_knee_link" pos="-0.078273 -0.0021489 -0.17734" quat="0.996179 0 0.0873386 0">
              <inertial pos="0.005457 -0.003964 -0.12074" quat="0.923439 0.0345276 0.0116333 -0.382012" mass="1.932" diaginertia="0.011374 0.0112843 0.00146452"/>
              <geom size="0.0701505 0.150005" pos="0 4.72225e-05 -0.150005" quat="1 0.000157403 0 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
              <body name="right_ankle_pitch_link" pos="0 9.4445e-05 -0.30001">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06"/>
                <geom size="0.0701505 0.008779" pos="0 0 -0.008779" type="capsule" rgba="0.7 0.7 0.75 1"/>
                <body name="right_ankle_roll_link" pos="0 0 -0.017558">
                  <inertial pos="0.026505 0 -0.016425" quat="0.000481092 0.728482 0.000618967 0.685065" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621"/>
                  <geom size="0.005" pos="-0.05 0.025 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <geom size="0.005" pos="-0.05 -0.025 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <geom size="0.005" pos="0.12 0.03 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <geom size="0.005" pos="0.12 -0.03 -0.03" rgba="0.2 0.2 0.2 1"/>
                  <body name="right_toe_link" pos="0.1 0 -0.02"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist_yaw_link">
        <inertial pos="0.003494 0.000233 0.018034" quat="0.289697 0.591001 -0.337795 0.672821" mass="0.214" diaginertia="0.000163531 0.000107714 0.000102205"/>
        <joint name="waist_yaw_joint" range="-1.57 1.57" actuatorfrcrange="-88 88" armature="0.1"/>
        <geom size="0.0701505 0.0220891" pos="-0.00198175 0 0.022" quat="0.0449034 0 0.998991 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
        <body name="waist_roll_link" pos="-0.0039635 0 0.044">
          <inertial pos="0 2.3e-05 0" quat="0.5 0.5 -0.5 0.5" mass="0.086" diaginertia="8.245e-06 7.079e-06 6.339e-06"/>
          <joint name="waist_roll_joint" range="-0.52 0.52" actuatorfrcrange="-50 50" armature="0.1" axis="1 0 0"/>
          <body name="torso_link">
            <inertial pos="0.00203158 0.000339683 0.184568" quat="0.999803 -6.03319e-05 0.0198256 0.00131986" mass="7.818" diaginertia="0.121847 0.109825 0.0273735"/>
            <joint name="waist_pitch_joint" range="-0.52 0.52" actuatorfrcrange="-50 50" armature="0.1" axis="0 1 0"/>
            <geom size="0.0420903 0.100215" pos="0.0039563 5e-06 0.24778" quat="0.707107 -0.707107 0 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
            <geom size="0.0701505 0.123906" pos="0.001978 2.5e-06 0.12389" quat="0.00798213 0.00126386 -0.999967 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
            <geom size="0.0636824" pos="0 0 0.4" rgba="0.7 0.7 0.75 1"/>
            <geom size="0.0701505 0.0220891" pos="0.00198175 0 -0.022" quat="0.998991 0 -0.0449034 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
            <site name="imu_in_torso" size="0.01" pos="-0.03959 -0.00224 0.14792"/>
            <body name="head_link" pos="0.0039635 0 -0.044">
              <inertial pos="0.0001 0.0001 0.0001" mass="1.036" diaginertia="0.004 0.004 0.002"/>
            </body>
            <body name="head_mocap" pos="0 0 0.4"/>
            <body name="imu_in_torso" pos="-0.03959 -0.00224 0.14792"/>
            <body name="left_shoulder_pitch_link" pos="0.0039563 0.10022 0.24778" quat="0.990264 0.139201 1.38722e-05 -9.86868e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.654152 0.0130458 -0.326267 0.68225" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="left_shoulder_pitch_joint" range="-3.0892 1.149" actuatorfrcrange="-25 25" armature="0.1" axis="0 1 0"/>
              <geom size="0.03 0.025" pos="0 0.04 -0.01" quat="0.707107 0 0.707107 0" type="cylinder" rgba="0.7 0.7 0.7 1"/>
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.990268 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.00710317 0.712604" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="left_shoulder_roll_joint" range="-0.6 2.2515" actuatorfrcrange="-25 25" armature="0.1" axis="1 0 0"/>
                <geom size="0.03 0.015" pos="-0.004 0.006 -0.053" type="cylinder" rgba="0.7 0.7 0.7 1"/>
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032">
                  <inertial pos="0.010773 -0.002949 -0.072009" quat="0.716879 -0.0964829 -0.0679942 0.687134" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="left_shoulder_yaw_joint" range="-1.4 2" actuatorfrcrange="-25 25" armature="0.1"/>
                  <geom size="0.0254729 0.0410251" pos="0.0078915 0 -0.040259" quat="0.99532 0 -0.096631 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 0.004454 -0.010062" quat="0.541765 0.636132 0.388821 0.388129" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="left_elbow_joint" range="-1.0472 1.7" actuatorfrcrange="-25 25" armature="0.1" axis="0 1 0"/>
                    <geom size="0.0254729 0.0502582" pos="0.05 0.000943955 -0.005" quat="0.741447 0.0126658 -0.670892 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                    <body name="left_wrist_roll_link" pos="0.1 0.00188791 -0.01">
                      <inertial pos="0.0171394 0.000537591 4.8864e-07" quat="0.575338 0.411667 -0.574906 0.411094" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="left_wrist_roll_joint" range="-1.97222 1.97222" actuatorfrcrange="-25 25" armature="0.1" axis="1 0 0"/>
                      <geom size="0.0254729 0.019" pos="0.019 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                      <body name="left_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 -0.00111685 -0.00111658" quat="0.249998 0.661363 0.293036 0.643608" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="left_wrist_pitch_joint" range="-1.61443 1.61443" actuatorfrcrange="-5 5" armature="0.1" axis="0 1 0"/>
                        <geom size="0.0254729 0.023" pos="0.023 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                        <body name="left_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 0.000191745 0.00161742" quat="0.510571 0.526295 0.468078 0.493188" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="left_wrist_yaw_joint" range="-1.61443 1.61443" actuatorfrcrange="-5 5" armature="0.1"/>
                          <geom size="0.0222888 0.023" pos="0.023 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                          <body name="left_rubber_hand" pos="0.0415 0.003 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_shoulder_pitch_link" pos="0.0039563 -0.10021 0.24778" quat="0.990264 -0.139201 1.38722e-05 9.86868e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.68225 -0.326267 0.0130458 0.654152" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394"/>
              <joint name="right_shoulder_pitch_joint" range="-3.0892 1.149" actuatorfrcrange="-25 25" armature="0.1" axis="0 1 0"/>
              <geom size="0.03 0.025" pos="0 -0.04 -0.01" quat="0.707107 0 0.707107 0" type="cylinder" rgba="0.7 0.7 0.7 1"/>
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.990268 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.00710317 -0.0196223 0.701256" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977"/>
                <joint name="right_shoulder_roll_joint" range="-2.2515 0.6" actuatorfrcrange="-25 25" armature="0.1" axis="1 0 0"/>
                <geom size="0.03 0.015" pos="-0.004 -0.006 -0.053" type="cylinder" rgba="0.7 0.7 0.7 1"/>
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032">
                  <inertial pos="0.010773 0.002949 -0.072009" quat="0.687134 -0.0679942 -0.0964829 0.716879" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661"/>
                  <joint name="right_shoulder_yaw_joint" range="-2 1.4" actuatorfrcrange="-25 25" armature="0.1"/>
                  <geom size="0.0254729 0.0410251" pos="0.0078915 0 -0.040259" quat="0.99532 0 -0.096631 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518">
                    <inertial pos="0.064956 -0.004454 -0.010062" quat="0.388129 0.388821 0.636132 0.541765" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353"/>
                    <joint name="right_elbow_joint" range="-1.0472 1.7" actuatorfrcrange="-25 25" armature="0.1" axis="0 1 0"/>
                    <geom size="0.0254729 0.0502582" pos="0.05 -0.000943955 -0.005" quat="0.741447 -0.0126658 -0.670892 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                    <body name="right_wrist_roll_link" pos="0.1 -0.00188791 -0.01">
                      <inertial pos="0.0171394 -0.000537591 4.8864e-07" quat="0.411667 0.575338 -0.411094 0.574906" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05"/>
                      <joint name="right_wrist_roll_joint" range="-1.97222 1.97222" actuatorfrcrange="-25 25" armature="0.1" axis="1 0 0"/>
                      <geom size="0.0254729 0.019" pos="0.019 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                      <body name="right_wrist_pitch_link" pos="0.038 0 0">
                        <inertial pos="0.0229999 0.00111685 -0.00111658" quat="0.643608 0.293036 0.661363 0.249998" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648"/>
                        <joint name="right_wrist_pitch_joint" range="-1.61443 1.61443" actuatorfrcrange="-5 5" armature="0.1" axis="0 1 0"/>
                        <geom size="0.0254729 0.023" pos="0.023 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                        <body name="right_wrist_yaw_link" pos="0.046 0 0">
                          <inertial pos="0.0708244 -0.000191745 0.00161742" quat="0.493188 0.468078 0.526295 0.510571" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566"/>
                          <joint name="right_wrist_yaw_joint" range="-1.61443 1.61443" actuatorfrcrange="-5 5" armature="0.1"/>
                          <geom size="0.0222888 0.023" pos="0.023 0 0" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.7 0.7 0.75 1"/>
                          <body name="right_rubber_hand" pos="0.0415 -0.003 0"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="pelvis" body2="waist_yaw_link"/>
    <exclude body1="pelvis" body2="torso_link"/>
    <exclude body1="left_hip_pitch_link" body2="waist_yaw_link"/>
    <exclude body1="left_hip_pitch_link" body2="torso_link"/>
    <exclude body1="right_hip_pitch_link" body2="waist_yaw_link"/>
    <exclude body1="right_hip_pitch_link" body2="torso_link"/>
    <exclude body1="waist_yaw_link" body2="torso_link"/>
    <exclude body1="torso_link" body2="left_shoulder_roll_link"/>
    <exclude body1="torso_link" body2="right_shoulder_roll_link"/>
    <exclude body1="left_elbow_link" body2="left_wrist_pitch_link"/>
    <exclude body1="left_wrist_roll_link" body2="left_wrist_yaw_link"/>
    <exclude body1="right_elbow_link" body2="right_wrist_pitch_link"/>
    <exclude body1="right_wrist_roll_link" body2="right_wrist_yaw_link"/>
  </contact>

  <actuator>
    <general name="waist_yaw_joint" joint="waist_yaw_joint" ctrlrange="-1.57 1.57" forcelimited="true" forcerange="-88 88" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="waist_roll_joint" joint="waist_roll_joint" ctrlrange="-0.52 0.52" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="waist_pitch_joint" joint="waist_pitch_joint" ctrlrange="-0.52 0.52" forcelimited="true" forcerange="-50 50" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="left_shoulder_pitch_joint" joint="left_shoulder_pitch_joint" ctrlrange="-3.0892 1.149" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="left_shoulder_roll_joint" joint="left_shoulder_roll_joint" ctrlrange="-0.6 2.2515" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="left_shoulder_yaw_joint" joint="left_shoulder_yaw_joint" ctrlrange="-1.4 2" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="left_elbow_joint" joint="left_elbow_joint" ctrlrange="-1.0472 1.7" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="left_wrist_roll_joint" joint="left_wrist_roll_joint" ctrlrange="-1.97222 1.97222" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="left_wrist_pitch_joint" joint="left_wrist_pitch_joint" ctrlrange="-1.61443 1.61443" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="left_wrist_yaw_joint" joint="left_wrist_yaw_joint" ctrlrange="-1.61443 1.61443" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="right_shoulder_pitch_joint" joint="right_shoulder_pitch_joint" ctrlrange="-3.0892 1.149" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="right_shoulder_roll_joint" joint="right_shoulder_roll_joint" ctrlrange="-2.2515 0.6" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="right_shoulder_yaw_joint" joint="right_shoulder_yaw_joint" ctrlrange="-2 1.4" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="right_elbow_joint" joint="right_elbow_joint" ctrlrange="-1.0472 1.7" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="right_wrist_roll_joint" joint="right_wrist_roll_joint" ctrlrange="-1.97222 1.97222" forcelimited="true" forcerange="-25 25" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="right_wrist_pitch_joint" joint="right_wrist_pitch_joint" ctrlrange="-1.61443 1.61443" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
    <general name="right_wrist_yaw_joint" joint="right_wrist_yaw_joint" ctrlrange="-1.61443 1.61443" forcelimited="true" forcerange="-5 5" input="pos" biastype="affine" gainprm="100" biasprm="0 -100 -10"/>
  </actuator>

  <sensor>
    <framequat objtype="site" objname="imu_in_pelvis" name="orientation" noise="0.001"/>
    <framepos objtype="site" objname="imu_in_pelvis" name="position" noise="0.001"/>
    <gyro site="imu_in_pelvis" name="angular-velocity" cutoff="34.9" noise="0.005"/>
  </sensor>
</mujoco>
