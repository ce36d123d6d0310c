<!--
  Crazyflie-class quadrotor (27 g, 92 mm motor-to-motor diagonal) matching ocp.models.quadrotor.

  * Body frame: x forward, y left, z up; the body origin is the centre of mass.
  * Rotors in X configuration at 1 (+d, -d), 2 (-d, -d), 3 (-d, +d), 4 (+d, +d), d = 0.046 / sqrt(2).
  * Actuator i applies thrust f_i (N) along body z at rotor site i, plus a yaw reaction torque
    0.006 f_i with sign (-, +, -, +), so tz = 0.006 (-f1 + f2 - f3 + f4). Rotors 1 and 3 spin
    counter-clockwise, 2 and 4 clockwise (seen from above).
  * Mass and inertia come only from the explicit <inertial>: inertiafromgeom="false" and every geom
    has mass 0. Visual geoms do not collide; one massless collision box (group 3, hidden) lets the
    vehicle land on the floor instead of falling through it.
-->
<mujoco model="quadrotor">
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
    <material name="board" rgba="0.1 0.45 0.2 1"/>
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
      <general ctrlrange="0 0.15"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" castshadow="true"
           diffuse="0.6 0.6 0.6"/>
    <light name="fill" pos="-3 3 4" dir="1 -1 -1" castshadow="false" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="20 20 0.1" material="floor"/>
    <camera name="overview" pos="3.5 -3.5 3.0" xyaxes="0.707 0.707 0 -0.265 0.265 0.927" fovy="50"/>

    <body name="quadrotor" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="1.4e-5 1.4e-5 2.17e-5"/>
      <camera name="chase" mode="trackcom" pos="-0.5 -0.25 0.25"
              xyaxes="0.447 -0.894 0 0.365 0.183 0.913" fovy="45"/>

      <geom name="board" class="visual" type="box" size="0.016 0.016 0.003" material="board"/>
      <geom name="battery" class="visual" type="box" size="0.012 0.008 0.004" pos="0 0 0.007"
            material="frame"/>
      <geom name="arm13" class="visual" type="capsule" size="0.0025" material="frame"
            fromto="0.0325269119345812 -0.0325269119345812 0 -0.0325269119345812 0.0325269119345812 0"/>
      <geom name="arm24" class="visual" type="capsule" size="0.0025" material="frame"
            fromto="-0.0325269119345812 -0.0325269119345812 0 0.0325269119345812 0.0325269119345812 0"/>
      <geom name="hull" class="collision" type="box" size="0.04 0.04 0.01"/>

      <site name="rotor1" pos="0.0325269119345812 -0.0325269119345812 0" group="5"/>
      <site name="rotor2" pos="-0.0325269119345812 -0.0325269119345812 0" group="5"/>
      <site name="rotor3" pos="-0.0325269119345812 0.0325269119345812 0" group="5"/>
      <site name="rotor4" pos="0.0325269119345812 0.0325269119345812 0" group="5"/>

      <geom name="motor1" class="visual" type="cylinder" size="0.004 0.005" material="motor"
            pos="0.0325269119345812 -0.0325269119345812 0.003"/>
      <geom name="motor2" class="visual" type="cylinder" size="0.004 0.005" material="motor"
            pos="-0.0325269119345812 -0.0325269119345812 0.003"/>
      <geom name="motor3" class="visual" type="cylinder" size="0.004 0.005" material="motor"
            pos="-0.0325269119345812 0.0325269119345812 0.003"/>
      <geom name="motor4" class="visual" type="cylinder" size="0.004 0.005" material="motor"
            pos="0.0325269119345812 0.0325269119345812 0.003"/>
      <geom name="prop1" class="visual" type="cylinder" size="0.0225 0.0008" material="prop_front"
            pos="0.0325269119345812 -0.0325269119345812 0.009"/>
      <geom name="prop2" class="visual" type="cylinder" size="0.0225 0.0008" material="prop_rear"
            pos="-0.0325269119345812 -0.0325269119345812 0.009"/>
      <geom name="prop3" class="visual" type="cylinder" size="0.0225 0.0008" material="prop_rear"
            pos="-0.0325269119345812 0.0325269119345812 0.009"/>
      <geom name="prop4" class="visual" type="cylinder" size="0.0225 0.0008" material="prop_front"
            pos="0.0325269119345812 0.0325269119345812 0.009"/>
    </body>
  </worldbody>

  <actuator>
    <general name="thrust1" class="rotor" site="rotor1" gear="0 0 1 0 0 -0.006"/>
    <general name="thrust2" class="rotor" site="rotor2" gear="0 0 1 0 0 0.006"/>
    <general name="thrust3" class="rotor" site="rotor3" gear="0 0 1 0 0 -0.006"/>
    <general name="thrust4" class="rotor" site="rotor4" gear="0 0 1 0 0 0.006"/>
  </actuator>
</mujoco>
