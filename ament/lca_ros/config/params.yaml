# The lca_ros nodes' ROS parameters at their declared defaults (`lca-ros docs params` writes this file;
# tests/cli/test_docs.py compares them). Load it with --params-file, e.g.
#   ros2 run lca_ros dual unicycle --ros-args --params-file params.yaml
#   ros2 launch lca_ros lca.launch.py params_file:=params.yaml
#   lca-ros launch unicycle --params-file params.yaml
# A value set here wins over --set and over the scenario's own options (sim/scenarios/*.yaml): keep the
# lines you mean to set. /**/NODE is that node in any namespace; /** every node. lca-ros launch and
# lca.launch.py set graph_id, wait_launcher and exit_when_done themselves, after this file.
/**:
  ros__parameters:
    graph_id: 0  # the graph the node belongs to: the plant stamps its requests with it, the solver nodes serve them first (0: none; lca-ros launch draws one); [0, 9223372036854775807]
    node_timeout: 30.0  # seconds a node may fall silent (the lease of its DDS liveliness) or the graph make no progress before a watcher names the node; (0, inf)
/**/tracker:
  ros__parameters:
    tracker_iters: 2  # warm-started iLQR iterations per (x, u)-update, eq. (6b) (the paper's 10); [1, inf)
    tracker_tol: 1.0e-06  # iLQR stopping tolerance on the relative cost decrease; [0, 1e6]
/**/dual:
  ros__parameters:
    rho: 0.5  # initial ADMM penalty rho^0 of each solve (the paper's 25); (0, inf)
    tol: 0.01  # convergence threshold on both squared residuals; (0, inf)
    max_iters: 1000  # ADMM iteration limit per solve; [1, inf)
    balance_rho: true  # adapt rho by rho_rule (false: rho stays rho^0)
    mu: 10.0  # residual balancing: rescale rho when one residual exceeds mu times the other; [1, 1e6]
    tau: 2.0  # residual balancing: the factor rho is multiplied or divided by; [1, 1e3]
    rho_max: 10000.0  # upper bound of rho under either rule; (0, inf)
    stall_iters: 50  # iterations without progress of the primal residual that end a constrained solve as stalled (0: never); [0, inf)
    rho_rule: spectral  # penalty rule: 'spectral' (Xu et al. 2017, balancing as its fallback) or 'balance' (residual balancing, Boyd et al. eq. 3.13); balance / spectral
/**/plant:
  ros__parameters:
    mpc: false  # receding horizon: re-solve every mpc_every steps (--mpc)
    mpc_mode: shrinking  # 'shrinking' (re-solve the remaining steps to the final time) or 'receding' (the same horizon from every state); shrinking / receding
    mpc_hold: 1.0  # shrinking: seconds the last feedback law holds the plan's final state after the final time; [0, 1e6]
    mpc_every: 5  # re-solve every this many plant steps; [1, 1000000]
    mpc_steps: 0  # receding: closed-loop length in steps (0: twice the horizon); [0, 100000000]
    mpc_max_iters: 0  # ADMM iterations per re-solve (0: no cap); [0, 10000000]
    mpc_deadline: 0.8  # a re-solve's time budget, as a fraction of the time to the next boundary (0: none); [0, 1]
    mpc_margin: 1.0  # tighten the planner's state constraints (and grow its obstacles) by this many times the largest model error the plant has measured along their normals, the state reached against the state its plan predicted (core/tighten.py; 0: the sets as they are); [0, 1000]
    mpc_lockstep: false  # simulated time: at each re-solve the plant waits for its plan, planned from the state now (false: wall clock, a late re-solve is an overrun)
    plant_rate_hz: 50.0  # plant steps per second (wall clock); [0.001, 10000]
    plant_integrator: rk4  # 'rk4' (plant_substeps per step), 'model' (the solver's discretisation) or 'mujoco' (MuJoCo steps the scenario's mujoco_model, plant_substeps per step); rk4 / model / mujoco
    plant_substeps: 10  # RK4 (or MuJoCo) substeps per plant step; [1, 10000]
    mismatch: '{}'  # system parameters scaled in the plant, a YAML mapping, e.g. {m_p: 1.2} (u_gain: every input)
    noise: false  # process noise H w where the problem has H (linear2d-noise)
    noise_std: 0.0  # std of Gaussian noise added to the state each step; [0, 1e6]
    noise_seed: 0  # seed of the process noise; [0, 2147483647]
    wait_launcher: false  # wait for the launcher before the first request (the launcher sets it)
    exit_when_done: false  # end the plant's process once the closed loop is done and its summary delivered (lca.launch.py sets it: the launch ends with the plant)
    plant_interface: sim  # 'sim' (the plant simulates the system) or 'robot' (unicycle: it drives a robot it does not simulate: Twist on /cmd_vel, the state from Odometry on /odom, one step per dt); sim / robot
    odom_timeout: 1.0  # robot: odometry older than this many seconds stops the robot (a zero Twist) and aborts the run (stop_reason odom_stale); (0, 1e6]
    odom_lockstep: false  # robot: each step waits for the odometry that answers its command (a stand-in robot with robot_lockstep; false: the latest odometry each tick)
/**/robot:
  ros__parameters:
    robot_rate_hz: 50.0  # stand-in robot: integration steps and odometry messages per second (real time); [0.001, 10000]
    robot_lockstep: false  # stand-in robot: one step of the plant's integrator (dt, plant_substeps) per command, its odometry right after (simulated time; false: real time)
    robot_latency: 0.0  # stand-in robot: seconds between a command's arrival and its application (real time); [0, 60]
    robot_noise_std: 0.0  # stand-in robot: std of Gaussian noise added to (x, y, theta) each step; [0, 1e6]
    robot_noise_seed: 0  # stand-in robot: seed of its noise; [0, 2147483647]
    robot_cmd_timeout: 0.5  # stand-in robot: with no command for this many seconds it stops, as a base does (0: never; real time); [0, 1e6]
    robot_odom_fault: 0.0  # stand-in robot: seconds after its first command at which its odometry stops, commands still taken (a sensor fault; 0: never); [0, 1e6]
    robot_sim: kinematic  # stand-in robot: what it is, the kinematic unicycle or a differential-drive base on MuJoCo (robot_model; docs/robot.md); kinematic / mujoco
    robot_model: diffdrive.xml  # stand-in robot, robot_sim=mujoco: the base's MJCF file (a bare name: sim/models/NAME)
    robot_odom_source: truth  # stand-in robot, robot_sim=mujoco: its odometry, the chassis' true pose or dead reckoning from the wheels' joint angles (drifts when they slip); truth / encoders
    robot_wheel_friction: 0.0  # stand-in robot, robot_sim=mujoco: the tires' and the floor's sliding friction (0: the model's); [0, 10]
    robot_torque_limit: 0.0  # stand-in robot, robot_sim=mujoco: each wheel motor's torque limit, N m (0: the model's); [0, 1e6]
