<!--
  DARwIn-OP (ROBOTIS OP), written for this project from the published facts in DARWIN_OP.md:
  20 hinge joints (servo IDs 1-20) with the published limits, link masses (total 3.106 kg), link lengths
  (thigh 93 mm, calf 93 mm, ankle-to-sole 33.5 mm, sole to body origin 341.7 mm), standing height 0.455 m
  and the head camera (HFOV 1.0123 rad at 4:3, i.e. fovy 45.12 deg).

  Primitive geoms only (boxes, capsules, spheres) so MJX collides them fully. Only the two foot boxes
  (104 x 66 mm soles) collide (contype 1, conaffinity 0); everything else is visual/inertial only.

  Frame: x forward, y left, z up; the body origin is the torso frame, 341.7 mm above the soles.
  Joint signs are ours (the published ranges carry no sign convention we can check); each range has the
  published magnitudes, placed so that:
    Shoulder*  (pitch)  + = arm swings forward/up (about -y), range +-190 deg (turns nearly a full circle)
    ArmUpper*  (roll)   + = abduction (arm out to the side)              -75 ... 135
    ArmLower*  (elbow)  + = flexion                                      -70 ... 95
    PelvY*     (yaw)    + = toes turn outward                           -123 ... 53
    Pelv*      (roll)   + = abduction (foot out to the side)             -45 ... 59
    LegUpper*  (pitch)  - = flexion (thigh forward)                     -100 ... 29
    LegLower*  (knee)   + = flexion                                       -6 ... 130
    Ankle*     (pitch)  + = toes down (with the foot flat: leg leans back) -72 ... 80
    Foot*      (roll)   + = sole turns like the leg's abduction           -44 ... 63
    Neck (pan) +-90, Head (tilt, + = look down) -25 ... 55
  Left-side roll and yaw axes are mirrored so that one number means the same motion on both sides.
  The torso has no joint here: the scene decides (the demonstrator gets a free joint, the observer none).
  Actuators are position servos (Dynamixel MX-28: 2.5 N m stall torque), in servo-ID order.
-->
<mujoco model="darwin_op">
  <compiler angle="degree" autolimits="true"/>

  <default>
    <default class="darwin">
      <joint type="hinge" damping="0.3" armature="0.004" limited="true"/>
      <geom contype="0" conaffinity="0" group="1"/>
      <position kp="60" forcerange="-2.5 2.5" ctrllimited="true"/>
      <default class="sole">
        <geom type="box" size="0.052 0.033 0.006" contype="1" conaffinity="0" condim="3"
              friction="1.0 0.02 0.001" material="servo"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="shell" rgba="0.88 0.88 0.86 1"/>
    <material name="servo" rgba="0.22 0.22 0.24 1"/>
    <material name="visor" rgba="0.08 0.08 0.10 1"/>
  </asset>

  <worldbody>
    <body name="torso" pos="0 0 0.3417" childclass="darwin">
      <geom name="torso" type="box" pos="-0.005 0 -0.025" size="0.045 0.05 0.06" mass="0.976" material="shell"/>
      <body name="neck" pos="0 0 0.0235">
        <joint name="Neck" axis="0 0 1" range="-90 90"/>
        <geom type="capsule" fromto="0 0 -0.005 0 0 0.02" size="0.012" mass="0.024" material="servo"/>
        <body name="head" pos="0 0 0.02715">
          <joint name="Head" axis="0 1 0" range="-25 55"/>
          <geom name="head" type="sphere" pos="0.004 0 0.02" size="0.042" mass="0.150" material="shell"/>
          <geom name="visor" type="box" pos="0.03 0 0.032" size="0.016 0.03 0.012" mass="0.008" material="visor"/>
          <camera name="head_cam" pos="0.0332 0 0.0344" xyaxes="0 -1 0 0 0 1" fovy="45.12"/>
        </body>
      </body>

      <!-- arms: shoulder pitch at y = +-60.35 mm, roll offset (16 mm out, 21.65 mm down) -->
      <body name="shoulder_r" pos="0 -0.06035 0">
        <joint name="ShoulderR" axis="0 -1 0" range="-190 190"/>
        <geom type="box" pos="0 -0.008 -0.008" size="0.012 0.012 0.016" mass="0.026" material="servo"/>
        <body name="upper_arm_r" pos="0 -0.016 -0.02165">
          <joint name="ArmUpperR" axis="-1 0 0" range="-75 135"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.06" size="0.017" mass="0.168" material="servo"/>
          <body name="lower_arm_r" pos="0 0 -0.06">
            <joint name="ArmLowerR" axis="0 -1 0" range="-70 95"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.114" size="0.015" mass="0.059" material="shell"/>
          </body>
        </body>
      </body>
      <body name="shoulder_l" pos="0 0.06035 0">
        <joint name="ShoulderL" axis="0 -1 0" range="-190 190"/>
        <geom type="box" pos="0 0.008 -0.008" size="0.012 0.012 0.016" mass="0.026" material="servo"/>
        <body name="upper_arm_l" pos="0 0.016 -0.02165">
          <joint name="ArmUpperL" axis="1 0 0" range="-75 135"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.06" size="0.017" mass="0.168" material="servo"/>
          <body name="lower_arm_l" pos="0 0 -0.06">
            <joint name="ArmLowerL" axis="0 -1 0" range="-70 95"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.114" size="0.015" mass="0.059" material="shell"/>
          </body>
        </body>
      </body>

      <!-- legs: hip yaw at (-5, +-37, -93.55) mm; hip roll and pitch 28.65 mm below it -->
      <body name="pelvis_r" pos="-0.005 -0.037 -0.09355">
        <joint name="PelvYR" axis="0 0 -1" range="-123 53"/>
        <geom type="box" pos="0 0 -0.012" size="0.02 0.016 0.014" mass="0.167" material="servo"/>
        <body name="thigh1_r" pos="0 0 -0.02865">
          <joint name="PelvR" axis="-1 0 0" range="-45 59"/>
          <geom type="sphere" size="0.019" mass="0.119" material="servo"/>
          <body name="thigh_r">
            <joint name="LegUpperR" axis="0 1 0" range="-100 29"/>
            <geom type="capsule" fromto="0 0 -0.015 0 0 -0.078" size="0.021" mass="0.119" material="shell"/>
            <body name="calf_r" pos="0 0 -0.093">
              <joint name="LegLowerR" axis="0 1 0" range="-6 130"/>
              <geom type="capsule" fromto="0 0 -0.012 0 0 -0.081" size="0.019" mass="0.070" material="shell"/>
              <body name="ankle_r" pos="0 0 -0.093">
                <joint name="AnkleR" axis="0 1 0" range="-72 80"/>
                <geom type="box" size="0.018 0.016 0.016" mass="0.167" material="servo"/>
                <body name="foot_r">
                  <joint name="FootR" axis="-1 0 0" range="-44 63"/>
                  <geom name="sole_r" class="sole" pos="0.006 0 -0.0275" mass="0.079"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="pelvis_l" pos="-0.005 0.037 -0.09355">
        <joint name="PelvYL" axis="0 0 1" range="-123 53"/>
        <geom type="box" pos="0 0 -0.012" size="0.02 0.016 0.014" mass="0.167" material="servo"/>
        <body name="thigh1_l" pos="0 0 -0.02865">
          <joint name="PelvL" axis="1 0 0" range="-45 59"/>
          <geom type="sphere" size="0.019" mass="0.119" material="servo"/>
          <body name="thigh_l">
            <joint name="LegUpperL" axis="0 1 0" range="-100 29"/>
            <geom type="capsule" fromto="0 0 -0.015 0 0 -0.078" size="0.021" mass="0.119" material="shell"/>
            <body name="calf_l" pos="0 0 -0.093">
              <joint name="LegLowerL" axis="0 1 0" range="-6 130"/>
              <geom type="capsule" fromto="0 0 -0.012 0 0 -0.081" size="0.019" mass="0.070" material="shell"/>
              <body name="ankle_l" pos="0 0 -0.093">
                <joint name="AnkleL" axis="0 1 0" range="-72 80"/>
                <geom type="box" size="0.018 0.016 0.016" mass="0.167" material="servo"/>
                <body name="foot_l">
                  <joint name="FootL" axis="1 0 0" range="-44 63"/>
                  <geom name="sole_l" class="sole" pos="0.006 0 -0.0275" mass="0.079"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- servo IDs 1-20; each target limited to its joint's range (inheritrange: in radians, as the joint range
       is compiled; a ctrlrange written here in degrees would stay degrees, MuJoCo converts no control) -->
  <actuator>
    <position name="ShoulderR" joint="ShoulderR" class="darwin" inheritrange="1"/>
    <position name="ShoulderL" joint="ShoulderL" class="darwin" inheritrange="1"/>
    <position name="ArmUpperR" joint="ArmUpperR" class="darwin" inheritrange="1"/>
    <position name="ArmUpperL" joint="ArmUpperL" class="darwin" inheritrange="1"/>
    <position name="ArmLowerR" joint="ArmLowerR" class="darwin" inheritrange="1"/>
    <position name="ArmLowerL" joint="ArmLowerL" class="darwin" inheritrange="1"/>
    <position name="PelvYR" joint="PelvYR" class="darwin" inheritrange="1"/>
    <position name="PelvYL" joint="PelvYL" class="darwin" inheritrange="1"/>
    <position name="PelvR" joint="PelvR" class="darwin" inheritrange="1"/>
    <position name="PelvL" joint="PelvL" class="darwin" inheritrange="1"/>
    <position name="LegUpperR" joint="LegUpperR" class="darwin" inheritrange="1"/>
    <position name="LegUpperL" joint="LegUpperL" class="darwin" inheritrange="1"/>
    <position name="LegLowerR" joint="LegLowerR" class="darwin" inheritrange="1"/>
    <position name="LegLowerL" joint="LegLowerL" class="darwin" inheritrange="1"/>
    <position name="AnkleR" joint="AnkleR" class="darwin" inheritrange="1"/>
    <position name="AnkleL" joint="AnkleL" class="darwin" inheritrange="1"/>
    <position name="FootR" joint="FootR" class="darwin" inheritrange="1"/>
    <position name="FootL" joint="FootL" class="darwin" inheritrange="1"/>
    <position name="Neck" joint="Neck" class="darwin" inheritrange="1"/>
    <position name="Head" joint="Head" class="darwin" inheritrange="1"/>
  </actuator>
</mujoco>
