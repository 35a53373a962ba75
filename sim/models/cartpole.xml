<!-- The paper's cart-pole (eq. 20; lca_ros/systems/cartpole.py) in MJCF: the MuJoCo plant's nominal model
     (`plant_integrator: mujoco`, the scenario key `mujoco_model: cartpole.xml`).
     State x = (p, theta, p_dot, theta_dot) = (qpos, qvel) of the joints `slider`, `hinge`, in this order;
     theta = 0 hangs down (the hinge turns about -y: the pole's mass sits at p + l sin(theta), -l cos(theta)).
     The pole is a point mass m_p = 1 at l = 0.5 from the hinge (diaginertia at MuJoCo's minimum, mjMINVAL 1e-15),
     the cart m_c = 10; no damping, friction, armature, joint limits or contacts. The input is the force of the
     motor `force` on the slider; the plant sets it to force_limit * tanh(u / input_gain) (the system's map).
     The plant overrides timestep (dt / plant_substeps) and the integrator (RK4), and says so in its log. -->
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
    <joint damping="0" frictionloss="0" armature="0" limited="false"/>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <geom name="rail" type="capsule" fromto="-5 0 0 5 0 0" size="0.01" rgba="0.5 0.5 0.5 1"/>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="10" diaginertia="1 1 1"/>
      <geom name="cart" type="box" size="0.15 0.1 0.06" rgba="0.2 0.4 0.8 1"/>
      <body name="pole">
        <joint name="hinge" type="hinge" axis="0 -1 0"/>
        <inertial pos="0 0 -0.5" mass="1" diaginertia="1e-15 1e-15 1e-15"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.015" rgba="0.8 0.3 0.2 1"/>
        <geom name="bob" type="sphere" pos="0 0 -0.5" size="0.04" rgba="0.8 0.3 0.2 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
