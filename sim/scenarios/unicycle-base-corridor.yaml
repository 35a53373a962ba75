# The built-in scenario `unicycle-base-corridor` (`lca-ros solve unicycle-base-corridor`). Copy this file to
# make your own: `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
# `unicycle-base` (what the MuJoCo base can follow: |v| <= 1 m/s, |omega| <= 1.5 rad/s over 5 s) with
# `unicycle-corridor`'s corridor: x in [0, 1] for the first half, y in [1.5, 2.5] for the second. The
# constraint the margin (`mpc_margin`) holds against the base's physics (docs/mujoco.md).
name: unicycle-base-corridor
summary: "unicycle-base inside unicycle-corridor's corridor: the MuJoCo base's constrained run"
system: unicycle          # lca_ros.systems.unicycle: x = (p_x, p_y, theta), u = (v, omega)
integrator: euler
dt: 0.1
horizon: 50
goal: [3.0, 2.0, 0.0]
success: {indices: [0, 1], radius: 0.5}
costs: {stage: 0.1, terminal: 1000.0, input: 0.01}
cost_form: goal
initial_state: {distribution: normal}
reference: all
constraints:
  input: {lower: [-1.0, -1.5], upper: [1.0, 1.5]}
  bounds:
    - {name: "corridor x in [0, 1]", axis: 0, lower: 0.0, upper: 1.0, steps: [1, N/2]}
    - {name: "corridor y in [1.5, 2.5]", axis: 1, lower: 1.5, upper: 2.5, steps: [N/2 + 1, N]}
