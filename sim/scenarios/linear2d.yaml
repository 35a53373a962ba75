# The built-in scenario `linear2d` (`lca-ros solve linear2d`). Copy this file to make your own:
# `lca-ros solve my.yaml` reads the same keys (README, "Your own problem").
name: linear2d
summary: "2-D linear system (eq. 19) tracking a circle; exact LQR tracker"
system: linear2d          # lca_ros.systems.linear2d: x+ = A x + B u (eq. 19), already discrete
dt: 1.0
horizon: 20
track: circle             # the planner tracks the circle s_t (lca_ros.systems.linear2d.reference_signal), no goal
success: {indices: [0, 1], radius: 0.5}
reference: all
costs: {stage: 1.0, terminal: 1.0, input: 0.001}
initial_state: {distribution: zeros}
