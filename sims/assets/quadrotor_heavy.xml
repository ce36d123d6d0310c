<!--
  450-class quadrotor (1.3 kg, thrust-to-weight 4) with the same conventions as quadrotor.xml:

  * Body frame x forward, y left, z up, origin at the centre of mass.
  * Rotors in X configuration at 1 (+d, -d), 2 (-d, -d), 3 (-d, +d), 4 (+d, +d), d = 0.225 / sqrt(2).
  * Thrust 0..12.75 N per rotor along body z, yaw reaction 0.016 N m per N with sign (-, +, -, +).
  * Mass and inertia (0.015, 0.015, 0.027) kg m^2 only from the explicit <inertial>.
-->
<mujoco model="quadrotor_heavy">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" density="0" viscosity="0" integrator="implicitfast"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <map znear="0.005"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" width="256" height="1536"
             rgb1="0.55 0.7 0.85" rgb2="0.15 0.2 0.3"/>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.25 0.3 0.35" rgb2="0.18 0.22 0.26" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true"/>
    <material name="frame" rgba="0.12 0.12 0.14 1"/>
    <material name="board" rgba="0.2 0.3 0.6 1"/>
    <material name="motor" rgba="0.6 0.6 0.65 1"/>
    <material name="prop_front" rgba="0.85 0.2 0.15 0.8"/>
    <material name="prop_rear" rgba="0.2 0.2 0.2 0.8"/>
  </asset>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
    </default>
    <default class="collision">
      <geom contype="1" conaffinity="1" group="3" mass="0"/>
    </default>
    <default class="rotor">
      <general ctrlrange="0 12.75"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 8" dir="0 0 -1" directional="true" castshadow="true"
           diffuse="0.6 0.6 0.6"/>
    <light name="fill" pos="-3 3 4" dir="1 -1 -1" castshadow="false" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="40 40 0.1" material="floor"/>
    <camera name="overview" pos="5 -5 4" xyaxes="0.707 0.707 0 -0.3 0.3 0.905" fovy="50"/>

    <body name="quadrotor" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1.3" diaginertia="0.015 0.015 0.027"/>
      <camera name="chase" mode="trackcom" pos="-2.0 -1.0 1.0"
              xyaxes="0.447 -0.894 0 0.365 0.183 0.913" fovy="45"/>

      <geom name="board" class="visual" type="box" size="0.06 0.06 0.015" material="board"/>
      <geom name="battery" class="visual" type="box" size="0.07 0.03 0.02" pos="0 0 -0.035"
            material="frame"/>
      <geom name="arm13" class="visual" type="capsule" size="0.01" material="frame"
            fromto="0.159099025766973 -0.159099025766973 0 -0.159099025766973 0.159099025766973 0"/>
      <geom name="arm24" class="visual" type="capsule" size="0.01" material="frame"
            fromto="-0.159099025766973 -0.159099025766973 0 0.159099025766973 0.159099025766973 0"/>
      <geom name="hull" class="collision" type="box" size="0.19 0.19 0.06" pos="0 0 -0.02"/>

      <site name="rotor1" pos="0.159099025766973 -0.159099025766973 0" group="5"/>
      <site name="rotor2" pos="-0.159099025766973 -0.159099025766973 0" group="5"/>
      <site name="rotor3" pos="-0.159099025766973 0.159099025766973 0" group="5"/>
      <site name="rotor4" pos="0.159099025766973 0.159099025766973 0" group="5"/>

      <geom name="motor1" class="visual" type="cylinder" size="0.018 0.015" material="motor"
            pos="0.159099025766973 -0.159099025766973 0.015"/>
      <geom name="motor2" class="visual" type="cylinder" size="0.018 0.015" material="motor"
            pos="-0.159099025766973 -0.159099025766973 0.015"/>
      <geom name="motor3" class="visual" type="cylinder" size="0.018 0.015" material="motor"
            pos="-0.159099025766973 0.159099025766973 0.015"/>
      <geom name="motor4" class="visual" type="cylinder" size="0.018 0.015" material="motor"
            pos="0.159099025766973 0.159099025766973 0.015"/>
      <geom name="prop1" class="visual" type="cylinder" size="0.127 0.002" material="prop_front"
            pos="0.159099025766973 -0.159099025766973 0.035"/>
      <geom name="prop2" class="visual" type="cylinder" size="0.127 0.002" material="prop_rear"
            pos="-0.159099025766973 -0.159099025766973 0.035"/>
      <geom name="prop3" class="visual" type="cylinder" size="0.127 0.002" material="prop_rear"
            pos="-0.159099025766973 0.159099025766973 0.035"/>
      <geom name="prop4" class="visual" type="cylinder" size="0.127 0.002" material="prop_front"
            pos="0.159099025766973 0.159099025766973 0.035"/>
    </body>
  </worldbody>

  <actuator>
    <general name="thrust1" class="rotor" site="rotor1" gear="0 0 1 0 0 -0.016"/>
    <general name="thrust2" class="rotor" site="rotor2" gear="0 0 1 0 0 0.016"/>
    <general name="thrust3" class="rotor" site="rotor3" gear="0 0 1 0 0 -0.016"/>
    <general name="thrust4" class="rotor" site="rotor4" gear="0 0 1 0 0 0.016"/>
  </actuator>
</mujoco>
