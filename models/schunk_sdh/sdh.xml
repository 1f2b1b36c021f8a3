<!-- Schunk SDH-style three-finger hand, 7 actuated DoF, six tactile pads. Sources: README.md.
     Palm frame: origin at the palm base (mounting face), z along the fingers. -->
<mujoco model="schunk_sdh">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="sdh">
      <joint damping="0.05" armature="0.002" frictionloss="0.005"/>
      <!-- The real SDH takes velocity commands and holds position: integrated-velocity servos. -->
      <intvelocity kp="8" inheritrange="1" ctrlrange="-1.5 1.5" forcerange="-3 3"/>
      <default class="sdh_visual">
        <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.55 0.56 0.58 1"/>
      </default>
      <default class="sdh_collision">
        <geom group="3" contype="1" conaffinity="1" density="0" condim="4" friction="1 0.01 0.0002"/>
      </default>
      <default class="sdh_pad">
        <!-- Elastomer skin. priority="2": a pad's friction, condim, solref and solimp set every
             contact it makes (MuJoCo: the higher priority geom's parameters win), so the
             pad-object coefficient is the pad's. Torsional = (3 pi / 16) mu a for a 5 mm patch
             radius a; rolling is MuJoCo's default. The composer sets mu per trial. Sources:
             README.md. -->
        <geom type="box" group="3" contype="1" conaffinity="1" density="0" condim="4" priority="2"
              friction="0.8 0.002356 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="sdh_pad_site">
        <site type="box" group="4" rgba="0.2 0.6 1 0.3"/>
      </default>
      <default class="sdh_knuckle">
        <joint range="0 1.5708"/>
      </default>
      <default class="sdh_flex">
        <joint axis="0 -1 0" range="-1.5708 1.5708"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="palm" childclass="sdh" gravcomp="1">
      <inertial pos="0 0 0.035" mass="1.2" diaginertia="0.0016 0.0016 0.0012"/>
      <geom class="sdh_visual" type="cylinder" size="0.047 0.03725" pos="0 0 0.03725"/>
      <geom class="sdh_collision" type="cylinder" size="0.047 0.03725" pos="0 0 0.03725"/>
      <site name="tcp" pos="0 0 0.16" size="0.005" group="5"/>
      <body name="f1_base" pos="0.019 0.033 0.0745" quat="1 0 0 0" gravcomp="1">
        <inertial pos="0 0 0.008" mass="0.08" diaginertia="2e-5 2e-5 1e-5"/>
        <joint name="f1_knuckle" class="sdh_knuckle" axis="0 0 1"/>
        <geom class="sdh_visual" type="cylinder" size="0.017 0.00825" pos="0 0 0.00825"/>
        <geom class="sdh_collision" type="cylinder" size="0.017 0.00825" pos="0 0 0.00825"/>
        <body name="f1_proximal" pos="0 0 0.0165" gravcomp="1">
          <inertial pos="0 0 0.043" mass="0.12" diaginertia="9e-5 9e-5 2e-5"/>
          <joint name="f1_proximal" class="sdh_flex"/>
          <geom class="sdh_visual" type="box" size="0.01 0.015 0.04325" pos="0 0 0.04325"/>
          <geom class="sdh_collision" type="box" size="0.01 0.015 0.04325" pos="0 0 0.04325"/>
          <geom name="f1_proximal_pad" class="sdh_pad" size="0.0015 0.015 0.04325" pos="-0.0115 0 0.04325"/>
          <site name="f1_proximal_pad" class="sdh_pad_site" size="0.0035 0.0155 0.0434" pos="-0.0115 0 0.04325"/>
          <body name="f1_distal" pos="0 0 0.0865" gravcomp="1">
            <inertial pos="0 0 0.03" mass="0.08" diaginertia="4e-5 4e-5 1e-5"/>
            <joint name="f1_distal" class="sdh_flex"/>
            <geom class="sdh_visual" type="box" size="0.009 0.015 0.0305" pos="0 0 0.0305"/>
            <geom class="sdh_visual" type="cylinder" size="0.009 0.015" pos="0 0 0.0595" zaxis="0 1 0"/>
            <geom class="sdh_collision" type="box" size="0.009 0.015 0.0305" pos="0 0 0.0305"/>
            <geom class="sdh_collision" type="cylinder" size="0.009 0.015" pos="0 0 0.0595" zaxis="0 1 0"/>
            <geom name="f1_distal_pad" class="sdh_pad" size="0.0015 0.015 0.03375" pos="-0.0105 0 0.03375"/>
            <site name="f1_distal_pad" class="sdh_pad_site" size="0.0035 0.0155 0.0339" pos="-0.0105 0 0.03375"/>
          </body>
        </body>
      </body>
      <body name="f2_base" pos="0.019 -0.033 0.0745" quat="1 0 0 0" gravcomp="1">
        <inertial pos="0 0 0.008" mass="0.08" diaginertia="2e-5 2e-5 1e-5"/>
        <joint name="f2_knuckle" class="sdh_knuckle" axis="0 0 -1"/>
        <geom class="sdh_visual" type="cylinder" size="0.017 0.00825" pos="0 0 0.00825"/>
        <geom class="sdh_collision" type="cylinder" size="0.017 0.00825" pos="0 0 0.00825"/>
        <body name="f2_proximal" pos="0 0 0.0165" gravcomp="1">
          <inertial pos="0 0 0.043" mass="0.12" diaginertia="9e-5 9e-5 2e-5"/>
          <joint name="f2_proximal" class="sdh_flex"/>
          <geom class="sdh_visual" type="box" size="0.01 0.015 0.04325" pos="0 0 0.04325"/>
          <geom class="sdh_collision" type="box" size="0.01 0.015 0.04325" pos="0 0 0.04325"/>
          <geom name="f2_proximal_pad" class="sdh_pad" size="0.0015 0.015 0.04325" pos="-0.0115 0 0.04325"/>
          <site name="f2_proximal_pad" class="sdh_pad_site" size="0.0035 0.0155 0.0434" pos="-0.0115 0 0.04325"/>
          <body name="f2_distal" pos="0 0 0.0865" gravcomp="1">
            <inertial pos="0 0 0.03" mass="0.08" diaginertia="4e-5 4e-5 1e-5"/>
            <joint name="f2_distal" class="sdh_flex"/>
            <geom class="sdh_visual" type="box" size="0.009 0.015 0.0305" pos="0 0 0.0305"/>
            <geom class="sdh_visual" type="cylinder" size="0.009 0.015" pos="0 0 0.0595" zaxis="0 1 0"/>
            <geom class="sdh_collision" type="box" size="0.009 0.015 0.0305" pos="0 0 0.0305"/>
            <geom class="sdh_collision" type="cylinder" size="0.009 0.015" pos="0 0 0.0595" zaxis="0 1 0"/>
            <geom name="f2_distal_pad" class="sdh_pad" size="0.0015 0.015 0.03375" pos="-0.0105 0 0.03375"/>
            <site name="f2_distal_pad" class="sdh_pad_site" size="0.0035 0.0155 0.0339" pos="-0.0105 0 0.03375"/>
          </body>
        </body>
      </body>
      <body name="thumb_base" pos="-0.038 0 0.0745" quat="0 0 0 1" gravcomp="1">
        <inertial pos="0 0 0.008" mass="0.08" diaginertia="2e-5 2e-5 1e-5"/>
        <geom class="sdh_visual" type="cylinder" size="0.017 0.00825" pos="0 0 0.00825"/>
        <geom class="sdh_collision" type="cylinder" size="0.017 0.00825" pos="0 0 0.00825"/>
        <body name="thumb_proximal" pos="0 0 0.0165" gravcomp="1">
          <inertial pos="0 0 0.043" mass="0.12" diaginertia="9e-5 9e-5 2e-5"/>
          <joint name="thumb_proximal" class="sdh_flex"/>
          <geom class="sdh_visual" type="box" size="0.01 0.015 0.04325" pos="0 0 0.04325"/>
          <geom class="sdh_collision" type="box" size="0.01 0.015 0.04325" pos="0 0 0.04325"/>
          <geom name="thumb_proximal_pad" class="sdh_pad" size="0.0015 0.015 0.04325" pos="-0.0115 0 0.04325"/>
          <site name="thumb_proximal_pad" class="sdh_pad_site" size="0.0035 0.0155 0.0434" pos="-0.0115 0 0.04325"/>
          <body name="thumb_distal" pos="0 0 0.0865" gravcomp="1">
            <inertial pos="0 0 0.03" mass="0.08" diaginertia="4e-5 4e-5 1e-5"/>
            <joint name="thumb_distal" class="sdh_flex"/>
            <geom class="sdh_visual" type="box" size="0.009 0.015 0.0305" pos="0 0 0.0305"/>
            <geom class="sdh_visual" type="cylinder" size="0.009 0.015" pos="0 0 0.0595" zaxis="0 1 0"/>
            <geom class="sdh_collision" type="box" size="0.009 0.015 0.0305" pos="0 0 0.0305"/>
            <geom class="sdh_collision" type="cylinder" size="0.009 0.015" pos="0 0 0.0595" zaxis="0 1 0"/>
            <geom name="thumb_distal_pad" class="sdh_pad" size="0.0015 0.015 0.03375" pos="-0.0105 0 0.03375"/>
            <site name="thumb_distal_pad" class="sdh_pad_site" size="0.0035 0.0155 0.0339" pos="-0.0105 0 0.03375"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="palm" body2="f1_proximal"/>
    <exclude body1="palm" body2="f2_proximal"/>
    <exclude body1="palm" body2="thumb_proximal"/>
    <exclude body1="f1_base" body2="f2_base"/>
  </contact>

  <equality>
    <!-- One motor turns both finger bases: equal joint values about opposite axes. -->
    <joint name="knuckle_coupling" joint1="f2_knuckle" joint2="f1_knuckle" polycoef="0 1 0 0 0"
           solref="0.005 1"/>
  </equality>

  <actuator>
    <intvelocity class="sdh" name="knuckle" joint="f1_knuckle"/>
    <intvelocity class="sdh" name="f1_proximal" joint="f1_proximal"/>
    <intvelocity class="sdh" name="f1_distal" joint="f1_distal" forcerange="-2 2"/>
    <intvelocity class="sdh" name="f2_proximal" joint="f2_proximal"/>
    <intvelocity class="sdh" name="f2_distal" joint="f2_distal" forcerange="-2 2"/>
    <intvelocity class="sdh" name="thumb_proximal" joint="thumb_proximal"/>
    <intvelocity class="sdh" name="thumb_distal" joint="thumb_distal" forcerange="-2 2"/>
  </actuator>

  <sensor>
    <!-- Total normal force per pad; the 6 x 14 taxel grid is resolved from the same contacts. -->
    <touch name="f1_proximal_pad" site="f1_proximal_pad"/>
    <touch name="f1_distal_pad" site="f1_distal_pad"/>
    <touch name="f2_proximal_pad" site="f2_proximal_pad"/>
    <touch name="f2_distal_pad" site="f2_distal_pad"/>
    <touch name="thumb_proximal_pad" site="thumb_proximal_pad"/>
    <touch name="thumb_distal_pad" site="thumb_distal_pad"/>
  </sensor>
</mujoco>
