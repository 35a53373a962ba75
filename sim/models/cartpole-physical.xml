<!-- A mismatch model of the cart-pole, written here (not third-party): what eq. (20) leaves out.
     Same joints, actuator and conventions as cartpole.xml (theta = 0 hangs down), but
     - the pole is a uniform rod of mass 1 and length 1 (centre of mass at 0.5, inertia m L^2 / 12 about it),
       not a point mass: its inertia about the hinge is 1/3 instead of 1/4;
     - viscous damping 0.5 N s/m on the slider, 0.02 N m s/rad on the hinge, Coulomb friction 0.5 N on the
       slider and 0.01 N m on the hinge (frictionloss), armature 0.01 on the hinge;
     - the motor's force clipped at 90 N (forcerange), below the plan's force_limit 100 N.
     The plant runs it with `--set mujoco_model=cartpole-physical.xml` (docs/mujoco.md). -->
<mujoco model="cartpole">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="320" offheight="240"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.85 0.95" rgb2="0.35 0.45 0.6" width="64" height="64"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <geom name="rail" type="capsule" fromto="-5 0 0 5 0 0" size="0.01" rgba="0.5 0.5 0.5 1"/>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" damping="0.5" frictionloss="0.5"/>
      <inertial pos="0 0 0" mass="10" diaginertia="1 1 1"/>
      <geom name="cart" type="box" size="0.15 0.1 0.06" rgba="0.2 0.4 0.8 1"/>
      <body name="pole">
        <joint name="hinge" type="hinge" axis="0 -1 0" damping="0.02" frictionloss="0.01" armature="0.01"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="0.0833333 0.0833333 1e-6"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 -1" size="0.015" rgba="0.8 0.5 0.2 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="1" forcelimited="true" forcerange="-90 90"/>
  </actuator>
</mujoco>
