# The built-in scenario `unicycle-loworder-corridor-speed` (`lca-ros solve unicycle-loworder-corridor-speed`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
name: unicycle-loworder-corridor-speed
summary: "low-order unicycle, corridor and |v| <= 7 (a = u, eq. 22)"
system: unicycle          # lca_ros.systems.unicycle: x = (p_x, p_y, theta), u = (v, omega)
integrator: euler
dt: 0.1
horizon: 20
goal: [3.0, 2.0, 0.0]
success: {indices: [0, 1], radius: 0.5}
costs: {stage: 0.1, terminal: 1000.0, input: 0.01}
cost_form: goal
initial_state: {distribution: normal}
reference: [0, 1]
constraints:
  bounds:
    - {name: "corridor x in [0, 1]", axis: 0, lower: 0.0, upper: 1.0, steps: [1, N/2]}
    - {name: "corridor y in [1.5, 2.5]", axis: 1, lower: 1.5, upper: 2.5, steps: [N/2 + 1, N]}
  input: {name: "speed limit |v| <= 7", lower: [-7.0, null], upper: [7.0, null]}
