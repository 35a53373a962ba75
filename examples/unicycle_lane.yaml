# A user's problem: the built-in unicycle with a longer horizon, another goal, a lane and
# a speed limit.  Run:  lca-ros solve examples/unicycle_lane.yaml
scenario: unicycle-loworder
horizon: 30
x0: [0.0, 0.0, 0.0]
goal: [4.0, 1.0]
options: {tol: 0.01, max_iters: 1000}
constraints:
  bounds:
    - {name: "lane y in [-0.5, 1.5]", axis: 1, lower: -0.5, upper: 1.5, steps: [1, 30]}
  input: {name: "speed |v| <= 5", lower: [-5, null], upper: [5, null]}
