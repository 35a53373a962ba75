<!-- A differential-drive base for the stand-in robot (`lca-ros run robot unicycle --set robot_sim=mujoco`):
     lca_ros/mujoco/base.py reads it. What the code relies on, by name: the free joint `base` of body
     `chassis`; the hinges `left_wheel` and `right_wheel` (axis +y: a positive angle rolls the base
     forwards) with the velocity actuators `left_motor` and `right_motor` (their forcerange is the
     torque limit, N m); the wheels' cylinder geoms `left_tire` and `right_tire` (their radius is the
     wheel radius of the kinematics; the wheels' y offset is half the track) and the plane `floor`.
     The wheel-floor friction is the larger of the two geoms' (MuJoCo's rule); the caster's contact is
     frictionless, as a ball caster nearly is: condim 1 with priority 1, else the floor's condim 3 wins
     and the caster, fixed to the chassis, drags and chatters (as MuJoCo's own car.xml does).
     Elliptic friction cones: MuJoCo's default pyramidal ones are not isotropic, and the base slipped
     differently by heading (a start at yaw 0.64 turned the encoders' heading 0.21 rad off, at yaw 0 not).
     docs/robot.md has what was measured on it. -->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>

  <default>
    <geom contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001" solref="0.004 1"/>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" friction="1 0.005 0.0001"/>
    <light pos="0 0 3" dir="0 0 -1"/>

    <!-- origin at the wheels' axle (0.05 m above the floor at rest); mass 4 kg + 2 x 0.3 kg wheels + the
         caster, centre of mass 0.07 m behind the axle: the caster carries about 40 % of the weight, and a
         wheel torque braking at the limit (2 x 0.4 N m) does not lift it (m g 0.07 = 3.2 N m); the limit
         (2 x 0.4 N m / 0.05 m = 16 N, 3.4 m/s^2) binds before the tires slip (mu N = 0.6 x 45.6 N = 27 N).
         The tires are 5 mm wide: MuJoCo touches a cylinder at its two rims, and wider tires scrub when
         the base turns (turning in place, the yaw rate falls short by 1 % at 5 mm, 3.5 % at 1 cm) -->
    <body name="chassis" pos="0 0 0.05">
      <freejoint name="base"/>
      <geom name="body" type="box" size="0.16 0.1 0.03" pos="-0.08 0 0.04" mass="4" rgba="0.3 0.4 0.8 1"/>
      <geom name="caster" type="sphere" size="0.025" pos="-0.18 0 -0.025" mass="0.05" condim="1" priority="1"
            rgba="0.2 0.2 0.2 1"/>

      <body name="left_wheel_link" pos="0 0.125 0">
        <joint name="left_wheel" type="hinge" axis="0 1 0" damping="0" armature="0.0001"/>
        <geom name="left_tire" type="cylinder" size="0.05 0.0025" zaxis="0 1 0" mass="0.3" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="right_wheel_link" pos="0 -0.125 0">
        <joint name="right_wheel" type="hinge" axis="0 1 0" damping="0" armature="0.0001"/>
        <geom name="right_tire" type="cylinder" size="0.05 0.0025" zaxis="0 1 0" mass="0.3" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- wheel torque = kv (target - speed), clamped to +-forcerange (N m) -->
    <velocity name="left_motor" joint="left_wheel" kv="1" forcerange="-0.4 0.4"/>
    <velocity name="right_motor" joint="right_wheel" kv="1" forcerange="-0.4 0.4"/>
  </actuator>
</mujoco>
