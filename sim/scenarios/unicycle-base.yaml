# The built-in scenario `unicycle-base` (`lca-ros solve unicycle-base`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
# `unicycle` with what a physical base can follow: its plan starts at 9.8 m/s (the goal cost rushes),
# which the MuJoCo base (`lca-ros run robot unicycle-base --set robot_sim=mujoco`, docs/robot.md) with
# its 0.4 N m wheel motors cannot; here |v| <= 1 m/s, |omega| <= 1.5 rad/s over 5 s.
name: unicycle-base
summary: "unicycle to (3, 2) within a base's speeds (|v| <= 1, 5 s): the MuJoCo robot's"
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
