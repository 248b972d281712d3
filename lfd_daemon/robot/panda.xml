<!--
  Franka Emika Panda with hand, a table and a box to pick; written for lfd-daemon.

  Kinematics: the modified (Craig) DH parameters published in the Franka Control Interface
  documentation (frankaemika.github.io/docs/control_parameters.html): a = 0, 0, 0, 0.0825,
  -0.0825, 0, 0.088 m; d = 0.333, 0, 0.316, 0, 0.384, 0, 0 m; alpha = 0, -pi/2, pi/2, pi/2,
  -pi/2, pi/2, pi/2; flange d = 0.107 m; hand rotated -pi/4 about the flange z; TCP 0.1034 m
  below the flange. Each body frame is Trans_x(a) Rot_x(alpha) Trans_z(d) of its parent, so
  pos = (a, -d sin(alpha), d cos(alpha)) and quat = Rot_x(alpha).
  Joint limits and torque limits (87 Nm joints 1-4, 12 Nm joints 5-7): the same page.
  Link masses, centres of mass and inertias: the identified, physically feasible values of
  C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic Identification of
  the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
  Optimization", IEEE RA-L 4(4), 2019 (as also shipped in franka_ros' inertial.yaml).
  Hand 0.73 kg, fingers 0.015 kg each (franka_description). Armature 0.1 and damping 1 per
  arm joint (DESIGN.md). Geometry is simple capsules; arm links do not collide (only the hand,
  the finger pads, the table and the object do), which keeps the 1 kHz step cheap.
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="arm">
      <joint armature="0.1" damping="1"/>
      <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.9 0.9 0.9 1"/>
    </default>
    <default class="finger">
      <joint type="slide" range="0 0.04" armature="0.01" damping="5"/>
      <geom type="box" condim="4" friction="1.5 0.01 0.001" solref="0.004 1" rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="table" type="box" pos="0.5 0 -0.02" size="0.6 0.7 0.02" rgba="0.6 0.45 0.3 1"/>

    <body name="link0" childclass="arm">
      <inertial pos="-0.041018 -0.00014 0.049974" mass="0.629769"
        fullinertia="0.00315 0.00388 0.004285 8.2904e-07 0.00015 8.2299e-06"/>
      <geom size="0.06" fromto="0 0 0 0 0 0.14"/>
      <body name="link1" pos="0 0 0.333">
        <inertial pos="0.003875 0.002081 -0.04762" mass="4.970684"
          fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="joint1" axis="0 0 1" range="-2.8973 2.8973"/>
        <geom size="0.06" fromto="0 0 -0.19 0 0 0"/>
        <body name="link2" quat="0.70710678 -0.70710678 0 0">
          <inertial pos="-0.003141 -0.02872 0.003495" mass="0.646926"
            fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="joint2" axis="0 0 1" range="-1.7628 1.7628"/>
          <geom size="0.06" fromto="0 0 0 0 -0.19 0"/>
          <body name="link3" pos="0 -0.316 0" quat="0.70710678 0.70710678 0 0">
            <inertial pos="0.027518 0.039252 -0.066502" mass="3.228604"
              fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3" axis="0 0 1" range="-2.8973 2.8973"/>
            <geom size="0.055" fromto="0 0 -0.12 0.0825 0 0"/>
            <body name="link4" pos="0.0825 0 0" quat="0.70710678 0.70710678 0 0">
              <inertial pos="-0.05317 0.104419 0.027454" mass="3.587895"
                fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" axis="0 0 1" range="-3.0718 -0.0698"/>
              <geom size="0.055" fromto="0 0 0 -0.0825 0.12 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.70710678 -0.70710678 0 0">
                <inertial pos="-0.011953 0.041065 -0.038437" mass="1.225946"
                  fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="joint5" axis="0 0 1" range="-2.8973 2.8973"/>
                <geom size="0.05" fromto="0 0 -0.26 0 0.08 -0.1"/>
                <body name="link6" quat="0.70710678 0.70710678 0 0">
                  <inertial pos="0.060149 -0.014117 -0.010517" mass="1.666555"
                    fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="joint6" axis="0 0 1" range="-0.0175 3.7525"/>
                  <geom size="0.05" fromto="0 0 -0.03 0.088 0 0"/>
                  <body name="link7" pos="0.088 0 0" quat="0.70710678 0.70710678 0 0">
                    <inertial pos="0.010517 -0.004252 0.061597" mass="0.735522"
                      fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="joint7" axis="0 0 1" range="-2.8973 2.8973"/>
                    <geom size="0.04" fromto="0 0 0 0 0 0.107"/>
                    <body name="hand" pos="0 0 0.107" quat="0.92387953 0 0 -0.38268343">
                      <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
                      <geom name="hand" type="box" pos="0 0 0.03" size="0.02 0.1 0.03"
                        contype="1" conaffinity="1" group="0"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.005"/>
                      <body name="left_finger" pos="0 0 0.0584" childclass="finger">
                        <inertial pos="0 0.01 0.03" mass="0.015" diaginertia="2.4e-06 2.4e-06 4e-07"/>
                        <joint name="finger_left" axis="0 1 0"/>
                        <geom name="left_pad" pos="0 0.006 0.043" size="0.01 0.006 0.014"/>
                        <geom type="box" pos="0 0.012 0.015" size="0.01 0.006 0.015"
                          contype="0" conaffinity="0" group="1"/>
                      </body>
                      <body name="right_finger" pos="0 0 0.0584" childclass="finger">
                        <inertial pos="0 -0.01 0.03" mass="0.015" diaginertia="2.4e-06 2.4e-06 4e-07"/>
                        <joint name="finger_right" axis="0 -1 0"/>
                        <geom name="right_pad" pos="0 -0.006 0.043" size="0.01 0.006 0.014"/>
                        <geom type="box" pos="0 -0.012 0.015" size="0.01 0.006 0.015"
                          contype="0" conaffinity="0" group="1"/>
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

    <body name="object" pos="0.5 0 0.02">
      <freejoint name="object"/>
      <geom name="object" type="box" size="0.04 0.02 0.02" mass="0.1" condim="4"
        friction="1 0.01 0.001" rgba="0.8 0.2 0.2 1"/>
    </body>

    <!-- An unmodelled payload for disturbance tests: welded to the hand when enabled, so the
         physics carries its mass while the controller's qfrc_bias (arm dofs) does not. -->
    <body name="payload" pos="0 0 -1" gravcomp="1">
      <freejoint name="payload"/>
      <geom name="payload" type="sphere" size="0.02" mass="0.5" contype="0" conaffinity="0"
        group="2" rgba="0.2 0.2 0.8 1"/>
    </body>
  </worldbody>

  <contact>
    <exclude body1="left_finger" body2="right_finger"/>
  </contact>

  <equality>
    <weld name="payload" body1="hand" body2="payload" active="false"/>
  </equality>

  <actuator>
    <motor name="joint1" joint="joint1" ctrlrange="-87 87"/>
    <motor name="joint2" joint="joint2" ctrlrange="-87 87"/>
    <motor name="joint3" joint="joint3" ctrlrange="-87 87"/>
    <motor name="joint4" joint="joint4" ctrlrange="-87 87"/>
    <motor name="joint5" joint="joint5" ctrlrange="-12 12"/>
    <motor name="joint6" joint="joint6" ctrlrange="-12 12"/>
    <motor name="joint7" joint="joint7" ctrlrange="-12 12"/>
    <!-- Each finger is position-servoed to half the commanded width; the force limit stands
         for the Franka Hand's 70 N continuous grasping force shared by two fingers. -->
    <position name="finger_left" joint="finger_left" kp="1000" ctrlrange="0 0.04"
      forcerange="-35 35"/>
    <position name="finger_right" joint="finger_right" kp="1000" ctrlrange="0 0.04"
      forcerange="-35 35"/>
  </actuator>
</mujoco>
