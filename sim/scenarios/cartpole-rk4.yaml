# The built-in scenario `cartpole-rk4` (`lca-ros solve cartpole-rk4`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
name: cartpole-rk4
summary: "cart-pole with RK4 integration, N=40, force limit 100 N: a physically achievable swing-up"
system: cartpole          # lca_ros.systems.cartpole: x = (p, theta, p_dot, theta_dot), u = (force command,)
integrator: rk4
dt: 0.1
horizon: 40
goal: [0.0, 3.141592653589793, 0.0, 0.0]     # upright: theta = pi
success: {indices: [0, 1, 2, 3], angles: [1], radius: 0.5}
reference: all
costs: {stage: 0.1, terminal: 1000.0, input: 0.01}
cost_form: goal
initial_state: {distribution: uniform, low: 0.0, high: 1.0}
params: {force_limit: 100.0}     # a force that can swing the pole up
mujoco_model: cartpole.xml     # the MJCF model of `--set plant_integrator=mujoco` (sim/models/)
