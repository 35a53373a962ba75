# The simulated plant's default settings. What each one means, its type and range are declared once,
# in lca_ros/core/plant.py (PlantSettings), and listed in docs/ros2.md (Parameters); `lca-ros launch
# ... --set KEY=VALUE` or `lca-ros run plant ... --ros-args -p KEY:=VALUE` override them.
mpc: false
mpc_mode: shrinking
mpc_hold: 1.0
mpc_every: 5
mpc_steps: 0
mpc_max_iters: 0
mpc_deadline: 0.8
mpc_margin: 1.0
mpc_lockstep: false
plant_rate_hz: 50.0
plant_integrator: rk4
plant_substeps: 10
mismatch: {}
noise: false
noise_std: 0.0
noise_seed: 0
wait_launcher: false
exit_when_done: false
plant_interface: sim
odom_timeout: 1.0
odom_lockstep: false
