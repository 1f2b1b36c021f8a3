<!-- Kuka LWR 4+ (7 DoF), built from primitives. Sources of every number: README.md. -->
<mujoco model="kuka_lwr4">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="lwr4">
      <joint damping="0.5" frictionloss="0.05" armature="0.2"/>
      <!-- Joint impedance mode: a stiff PD servo per joint; kv is integrated implicitly. -->
      <position inheritrange="1"/>
      <default class="lwr4_visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" rgba="1 0.45 0.05 1"/>
      </default>
      <default class="lwr4_collision">
        <geom type="capsule" group="3" contype="1" conaffinity="1" density="0" condim="3"/>
      </default>
      <default class="lwr4_j170">
        <joint range="-2.96706 2.96706"/>
      </default>
      <default class="lwr4_j120">
        <joint range="-2.0944 2.0944"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Link frames coincide with joint frames; at zero pose the chain is pure z offsets. -->
    <body name="lwr4_base" childclass="lwr4">
      <inertial pos="0 0 0.05" mass="1.0" diaginertia="0.005 0.005 0.004"/>
      <geom class="lwr4_visual" type="cylinder" size="0.075 0.055" pos="0 0 0.055" rgba="0.3 0.3 0.3 1"/>
      <geom class="lwr4_collision" type="cylinder" size="0.075 0.055" pos="0 0 0.055"/>
      <body name="link1" pos="0 0 0.11" gravcomp="1">
        <inertial pos="0 0.02 0.11" mass="2.7" diaginertia="0.021 0.021 0.006"/>
        <joint name="joint1" class="lwr4_j170" axis="0 0 1" actuatorfrcrange="-176 176"/>
        <geom class="lwr4_visual" size="0.062" fromto="0 0 0.03 0 0 0.2005"/>
        <geom class="lwr4_collision" size="0.062" fromto="0 0 0.03 0 0 0.2005"/>
        <body name="link2" pos="0 0 0.2005" gravcomp="1">
          <inertial pos="0 -0.02 0.09" mass="2.7" diaginertia="0.021 0.021 0.006"/>
          <joint name="joint2" class="lwr4_j120" axis="0 -1 0" actuatorfrcrange="-176 176"/>
          <geom class="lwr4_visual" size="0.062" fromto="0 0 0 0 0 0.2"/>
          <geom class="lwr4_collision" size="0.062" fromto="0 0 0.04 0 0 0.2"/>
          <body name="link3" pos="0 0 0.2" gravcomp="1">
            <inertial pos="0 -0.02 0.11" mass="2.7" diaginertia="0.021 0.021 0.006"/>
            <joint name="joint3" class="lwr4_j170" axis="0 0 1" actuatorfrcrange="-100 100"/>
            <geom class="lwr4_visual" size="0.06" fromto="0 0 0 0 0 0.2"/>
            <geom class="lwr4_collision" size="0.06" fromto="0 0 0.04 0 0 0.2"/>
            <body name="link4" pos="0 0 0.2" gravcomp="1">
              <inertial pos="0 0.02 0.09" mass="2.7" diaginertia="0.021 0.021 0.006"/>
              <joint name="joint4" class="lwr4_j120" axis="0 1 0" actuatorfrcrange="-100 100"/>
              <geom class="lwr4_visual" size="0.06" fromto="0 0 0 0 0 0.2"/>
              <geom class="lwr4_collision" size="0.06" fromto="0 0 0.04 0 0 0.2"/>
              <body name="link5" pos="0 0 0.2" gravcomp="1">
                <inertial pos="0 0.02 0.1" mass="1.7" diaginertia="0.012 0.012 0.003"/>
                <joint name="joint5" class="lwr4_j170" axis="0 0 1" actuatorfrcrange="-100 100" armature="0.05"/>
                <geom class="lwr4_visual" size="0.055" fromto="0 0 0 0 0 0.19"/>
                <geom class="lwr4_collision" size="0.055" fromto="0 0 0.04 0 0 0.17"/>
                <body name="link6" pos="0 0 0.19" gravcomp="1">
                  <inertial pos="0 0 0" mass="1.6" diaginertia="0.004 0.004 0.003"/>
                  <joint name="joint6" class="lwr4_j120" axis="0 -1 0" actuatorfrcrange="-38 38" armature="0.05"/>
                  <geom class="lwr4_visual" type="sphere" size="0.062"/>
                  <geom class="lwr4_collision" type="sphere" size="0.06"/>
                  <body name="link7" gravcomp="1">
                    <inertial pos="0 0 0.06" mass="0.6" diaginertia="0.0008 0.0008 0.0008"/>
                    <joint name="joint7" class="lwr4_j170" axis="0 0 1" actuatorfrcrange="-38 38" armature="0.05"/>
                    <geom class="lwr4_visual" type="cylinder" size="0.04 0.039" pos="0 0 0.039" rgba="0.3 0.3 0.3 1"/>
                    <geom class="lwr4_collision" type="cylinder" size="0.04 0.02" pos="0 0 0.058"/>
                    <site name="flange" pos="0 0 0.078" size="0.005" group="5"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <custom>
    <!-- Joint velocity limits (rad/s) = 110,110,128,128,204,184,184 deg/s; MuJoCo has no such
         limit, so the trajectory generator reads them from here. -->
    <numeric name="lwr4_velocity_limits" data="1.91986 1.91986 2.23402 2.23402 3.56047 3.21141 3.21141"/>
  </custom>

  <contact>
    <exclude body1="lwr4_base" body2="link1"/>
    <exclude body1="link5" body2="link7"/>
  </contact>

  <actuator>
    <position class="lwr4" name="actuator1" joint="joint1" kp="2500" kv="120" forcerange="-176 176"/>
    <position class="lwr4" name="actuator2" joint="joint2" kp="2500" kv="120" forcerange="-176 176"/>
    <position class="lwr4" name="actuator3" joint="joint3" kp="1200" kv="60" forcerange="-100 100"/>
    <position class="lwr4" name="actuator4" joint="joint4" kp="1200" kv="60" forcerange="-100 100"/>
    <position class="lwr4" name="actuator5" joint="joint5" kp="600" kv="25" forcerange="-100 100"/>
    <position class="lwr4" name="actuator6" joint="joint6" kp="300" kv="12" forcerange="-38 38"/>
    <position class="lwr4" name="actuator7" joint="joint7" kp="150" kv="6" forcerange="-38 38"/>
  </actuator>
</mujoco>
