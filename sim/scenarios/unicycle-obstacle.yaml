# The built-in scenario `unicycle-obstacle` (`lca-ros solve unicycle-obstacle`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
name: unicycle-obstacle
summary: "unicycle avoiding the rectangle (1, 0.5)-(1.5, 1) (big-M MIQP planner)"
system: unicycle          # lca_ros.systems.unicycle: x = (p_x, p_y, theta), u = (v, omega)
integrator: euler
dt: 0.1
horizon: 20
goal: [3.0, 2.0, 0.0]
success: {indices: [0, 1], radius: 0.5}
costs: {stage: 0.1, terminal: 1000.0, input: 0.01}
cost_form: goal
initial_state: {distribution: normal}
reference: all
constraints:
  obstacles:
    - {name: "obstacle (1, 0.5)-(1.5, 1)", lower: [1.0, 0.5], upper: [1.5, 1.0]}
  workspace: {lower: [-10.0, -10.0, -12.566370614359172], upper: [10.0, 10.0, 12.566370614359172]}   # big-M bounds on r (4 pi on the heading)
