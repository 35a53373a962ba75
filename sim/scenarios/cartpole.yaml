# The built-in scenario `cartpole` (`lca-ros solve cartpole`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
name: cartpole
summary: "cart-pole swing-up, the authors' Euler model (m_c=10, 5 tanh(u) force), N=40"
system: cartpole          # lca_ros.systems.cartpole: x = (p, theta, p_dot, theta_dot), u = (force command,)
integrator: euler
dt: 0.1
horizon: 40
goal: [0.0, 3.141592653589793, 0.0, 0.0]     # upright: theta = pi
success: {indices: [0, 1, 2, 3], angles: [1], radius: 0.5}
reference: all
costs: {stage: 0.1, terminal: 1000.0, input: 0.01}
cost_form: goal
initial_state: {distribution: uniform, low: 0.0, high: 1.0}
# mu = 3: with Boyd's mu = 10 the two residuals of this model stay within a factor 10 of each other for
# hundreds of iterations, rho never moves and ADMM creeps at a fixed rate.
options: {mu: 3.0}
mujoco_model: cartpole.xml     # the MJCF model of `--set plant_integrator=mujoco` (sim/models/)
