# The simulated plant's settings when nothing else sets them: the one source of these defaults
# (`lca-ros launch ... --set KEY=VALUE` or `lca-ros run plant ... --ros-args -p KEY:=VALUE` override
# them; the plant node declares each as a read-only ROS parameter; ranges in lca_ros/nodes/common.py).
mpc: false             # receding horizon: re-solve every mpc_every steps (--mpc)
mpc_mode: shrinking    # shrinking: plan the remaining steps to the final time; receding: a full horizon each re-solve
mpc_hold: 1.0          # shrinking: seconds the plant holds the final state (LQR around it) after the final time
mpc_every: 5           # re-solve every this many plant steps
mpc_steps: 0           # closed-loop length in steps with mpc (0: twice the horizon)
mpc_max_iters: 0       # ADMM iterations per re-solve (0: no cap)
mpc_deadline: 0.8      # a re-solve's time budget, as a fraction of the time to the next boundary (0: none)
plant_rate_hz: 50.0    # plant steps per second (wall clock)
plant_integrator: rk4  # rk4 (plant_substeps per step) or model (the solver's own discretisation)
plant_substeps: 10     # RK4 substeps per plant step
mismatch: {}           # system parameters scaled in the plant, e.g. {m_p: 1.2}
noise: false           # process noise H w where the problem has H (linear2d-noise)
noise_std: 0.0         # std of Gaussian noise added to the state each step
noise_seed: 0          # seed of the process noise
wait_launcher: false   # wait for /lca/launcher before the first request (the launcher sets it)
