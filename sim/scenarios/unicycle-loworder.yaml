# The built-in scenario `unicycle-loworder` (`lca-ros solve unicycle-loworder`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
name: unicycle-loworder
summary: "unicycle planning in (x, y) only (eq. 21)"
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
