# The built-in scenario `quadrotor-loworder` (`lca-ros solve quadrotor-loworder`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
name: quadrotor-loworder
summary: "quadrotor planning in (x, y, z) only"
system: quadrotor         # lca_ros.systems.quadrotor: 12 states (position, attitude, their rates), 4 rotor inputs
integrator: euler
dt: 0.1
horizon: 20
goal: [3.0, 2.0, 1.5, 0, 0, 0, 0, 0, 0, 0, 0, 0]   # hover at (3, 2, 1.5)
success: {indices: [0, 1, 2], radius: 0.5}
costs: {stage: 0.1, terminal: 1000.0, input: 0.01, free: 0.01}   # free: the attitude and rates the reference leaves free
cost_form: goal
input_reference: hover    # the input cost is centred on the hover thrust (lca_ros.systems.quadrotor.hover_input)
initial_state: {distribution: normal}
reference: [0, 1, 2]
