# The paper's studies (`lca-ros experiment NAME`): which scenarios and methods make each table, the
# figures each writes, and the paper's own numbers beside which our rows are printed.
# Every row is solved from the same seeded initial states: those of the experiment's `family` scenario.
# An ADMM row is followed by the same row solved by the paper's algorithm (`--set variant=paper`),
# labelled "<label>, paper's ADMM", unless it says `paper_variant: false`.
# paper: {label: [iterations mean, iterations std, success %]}; the paper ran `paper_n_ics` starts.
paper_n_ics: 20
experiments:
  linear:
    title: "2-D linear system (eq. 19), with and without disturbance"
    family: linear2d
    rows:
      - {label: "Ours (deterministic)", scenario: linear2d}
      - {label: "Ours (noise)", scenario: linear2d-noise, noise: true}   # executed in closed loop on the noisy system
    figures: [linear_deterministic.png, linear_noise.png]
  cartpole:
    title: "Table 1: cart-pole"
    table: 1
    family: cartpole
    rows:
      - {label: "Ours", scenario: cartpole}
      - {label: "iLQR", scenario: cartpole, method: ilqr}
      - {label: "Ours (rk4)", scenario: cartpole-rk4}
      - {label: "iLQR (rk4)", scenario: cartpole-rk4, method: ilqr}
    figures: [cartpole_traces.png, cartpole_rk4_traces.png]
    paper:
      "Ours": [428.4, 328.7, 100.0]
      "iLQR": [52.5, 41.4, 10.0]
  unicycle:
    title: "Table 2: unicycle"
    table: 2
    family: unicycle
    rows:
      - {label: "Ours", scenario: unicycle}
      - {label: "Ours (corridor)", scenario: unicycle-corridor}
      - {label: "Ours (low order)", scenario: unicycle-loworder}
      - {label: "Ours (low order corr.)", scenario: unicycle-loworder-corridor}
      - {label: "Ours (low order, corr., vel constr)", scenario: unicycle-loworder-corridor-speed}
      - {label: "iLQR", scenario: unicycle, method: ilqr}
    figures: [unicycle_trajectories.png, unicycle_corridor.png, unicycle_loworder_speed.png, unicycle_convergence.png]
    paper:
      "Ours": [117.1, 6.3, 100.0]
      "Ours (corridor)": [214.1, 108.3, 100.0]
      "Ours (low order)": [113.8, 5.9, 100.0]
      "Ours (low order corr.)": [152.5, 51.5, 100.0]
      "Ours (low order, corr., vel constr)": [386.7, 74.1, 100.0]
      "iLQR": [6.6, 3.9, 20.0]
  quadrotor:
    title: "Table 3: quadrotor"
    table: 3
    family: quadrotor
    rows:
      - {label: "Ours", scenario: quadrotor}
      - {label: "Ours (low order)", scenario: quadrotor-loworder}
      - {label: "iLQR", scenario: quadrotor, method: ilqr}
    figures: [quadrotor_3d.png]
    paper:
      "Ours": [500.5, 83.6, 100.0]
      "Ours (low order)": [20103.6, 40500.0, 100.0]
      "iLQR": [4.5, 1.0, 0.0]
  obstacle:
    title: "Unicycle with a rectangular obstacle (appendix, MIQP planner)"
    family: unicycle
    rows:
      - {label: "Ours (obstacle)", scenario: unicycle-obstacle}
    figures: [unicycle_obstacle.png]
