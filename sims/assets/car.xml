<!--
  1:10 Ackermann RC car for the kinematic bicycle model ocp.models.bicycle.

  * Chassis frame: x forward, y left, z up, origin at the centre of the rear axle (the bicycle
    model's reference point), 0.05 m above the floor when the wheels touch it.
  * Wheelbase 0.26 m, track 0.2 m, wheel radius 0.05 m, total mass 1.54 kg.
  * Steering: each front wheel sits on a knuckle with a vertical hinge (kingpin through the wheel
    centre) driven by a position servo "steer_fl" / "steer_fr" (kp 20 N m/rad, joint damping
    0.4 N m s/rad, armature 0.002 kg m^2: critically damped with a 0.02 s time constant for small
    steps; the 2 N m torque limit caps the slew rate at 5 rad/s, 0.2 s per 60 degrees like a
    standard RC servo; range +-0.6 rad). The plant maps a bicycle steering angle to the two
    Ackermann wheel angles.
  * Drive: an open rear differential. The fixed tendon "rear_diff" has length
    (q_rl + q_rr) / 2 (the carrier angle), so the single motor "drive" on it puts half of its torque
    on each rear wheel while the wheels may turn at different speeds. The motor torque (N m, total
    at the axle) follows its command through a first-order lag of 0.05 s (dyntype filter).
  * Wheels and floor have friction 1; wheel bearings have a little viscous damping.
  * Mass and inertia come only from the explicit <inertial> elements (inertiafromgeom="false").
-->
<mujoco model="car">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast" cone="elliptic"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" width="256" height="1536"
             rgb1="0.55 0.7 0.85" rgb2="0.15 0.2 0.3"/>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.3 0.33 0.3" rgb2="0.24 0.27 0.24" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="floor" texture="grid" texrepeat="2 2" texuniform="true"/>
    <material name="body" rgba="0.1 0.35 0.8 1"/>
    <material name="chassis" rgba="0.15 0.15 0.17 1"/>
    <material name="tyre" rgba="0.08 0.08 0.08 1"/>
    <material name="rim" rgba="0.8 0.8 0.82 1"/>
  </asset>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
    </default>
    <default class="collision">
      <geom contype="1" conaffinity="0" group="3" mass="0"/>
    </default>
    <default class="tyre">
      <geom type="cylinder" size="0.05 0.02" zaxis="0 1 0" contype="1" conaffinity="0" mass="0"
            friction="1 0.005 0.0001" material="tyre"/>
    </default>
    <default class="rim">
      <geom type="box" size="0.035 0.021 0.008" contype="0" conaffinity="0" mass="0" group="2"
            material="rim"/>
    </default>
    <default class="wheel_joint">
      <joint type="hinge" axis="0 1 0" damping="5e-5"/>
    </default>
    <default class="steer_joint">
      <joint type="hinge" axis="0 0 1" range="-0.65 0.65" damping="0.4" armature="0.002"/>
    </default>
    <default class="steer_servo">
      <position kp="20" ctrlrange="-0.6 0.6" forcerange="-2 2"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 8" dir="0.3 0.2 -1" directional="true" castshadow="true"
           diffuse="0.6 0.6 0.6"/>
    <light name="fill" pos="-3 3 4" dir="1 -1 -1" castshadow="false" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="30 30 0.1" material="floor" friction="1 0.005 0.0001"/>
    <camera name="top" pos="0 0 6" xyaxes="1 0 0 0 1 0" fovy="45"/>

    <body name="chassis" pos="0 0 0.05">
      <freejoint name="root"/>
      <inertial pos="0.12 0 0.02" mass="1.3" diaginertia="0.0039 0.0177 0.0208"/>
      <camera name="chase" mode="trackcom" pos="-1.0 -0.5 0.6"
              xyaxes="0.405 -0.914 0 0.399 0.177 0.900" fovy="45"/>

      <geom name="plate" class="visual" type="box" size="0.2 0.07 0.005" pos="0.13 0 0.0"
            material="chassis"/>
      <geom name="shell" class="visual" type="box" size="0.14 0.075 0.03" pos="0.12 0 0.04"
            material="body"/>
      <geom name="cabin" class="visual" type="box" size="0.05 0.055 0.02" pos="0.09 0 0.085"
            material="body"/>
      <geom name="spoiler" class="visual" type="box" size="0.02 0.09 0.004" pos="-0.04 0 0.1"
            material="chassis"/>
      <geom name="bumper" class="visual" type="capsule" size="0.012" material="chassis"
            fromto="0.33 -0.07 0.0 0.33 0.07 0.0"/>
      <geom name="hull" class="collision" type="box" size="0.2 0.08 0.04" pos="0.13 0 0.04"/>

      <body name="wheel_rl" pos="0 0.1 0">
        <joint name="wheel_rl" class="wheel_joint"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.8e-5 6.25e-5 3.8e-5"/>
        <geom name="tyre_rl" class="tyre"/>
        <geom name="rim_rl" class="rim"/>
      </body>
      <body name="wheel_rr" pos="0 -0.1 0">
        <joint name="wheel_rr" class="wheel_joint"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.8e-5 6.25e-5 3.8e-5"/>
        <geom name="tyre_rr" class="tyre"/>
        <geom name="rim_rr" class="rim"/>
      </body>

      <body name="knuckle_fl" pos="0.26 0.1 0">
        <joint name="steer_fl" class="steer_joint"/>
        <inertial pos="0 0 0" mass="0.02" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="wheel_fl">
          <joint name="wheel_fl" class="wheel_joint"/>
          <inertial pos="0 0 0" mass="0.05" diaginertia="3.8e-5 6.25e-5 3.8e-5"/>
          <geom name="tyre_fl" class="tyre"/>
          <geom name="rim_fl" class="rim"/>
        </body>
      </body>
      <body name="knuckle_fr" pos="0.26 -0.1 0">
        <joint name="steer_fr" class="steer_joint"/>
        <inertial pos="0 0 0" mass="0.02" diaginertia="1e-5 1e-5 1e-5"/>
        <body name="wheel_fr">
          <joint name="wheel_fr" class="wheel_joint"/>
          <inertial pos="0 0 0" mass="0.05" diaginertia="3.8e-5 6.25e-5 3.8e-5"/>
          <geom name="tyre_fr" class="tyre"/>
          <geom name="rim_fr" class="rim"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="rear_diff">
      <joint joint="wheel_rl" coef="0.5"/>
      <joint joint="wheel_rr" coef="0.5"/>
    </fixed>
  </tendon>

  <actuator>
    <position name="steer_fl" class="steer_servo" joint="steer_fl"/>
    <position name="steer_fr" class="steer_servo" joint="steer_fr"/>
    <general name="drive" tendon="rear_diff" dyntype="filter" dynprm="0.05" gainprm="1"
             ctrlrange="-0.33 0.33"/>
  </actuator>
</mujoco>
