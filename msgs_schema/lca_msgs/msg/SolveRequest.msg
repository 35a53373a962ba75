# SolveRequest (client -> planner): starts a new optimal-control solve.

# Stamp and frame of the message.
std_msgs/Header header
# Identity of the requested solve.
uint64 solve_id
# State dimension n and initial state, n values.
uint32 state_dim
float64[] x0
# Input dimension m and warm-start inputs, N*m values row-major or empty.
uint32 input_dim
float64[] u_init
# Goal state (empty = scenario default).
float64[] goal
# Warm start of the duals (receding horizon): reuse the previous solve's v, w and rho, shifted
# by the steps its plan has advanced.
bool warm_start
uint32 shift
# ADMM iteration budget of this solve, 0 = the solver's max_iters. A receding-horizon loop caps
# its re-solves so that they keep up with the plant (real-time iteration: the warm start carries
# the unfinished iterations into the next re-solve).
uint32 max_iterations
# Time budget in seconds from header.stamp, 0 = none: the solve ends at the last ADMM iteration
# that fits in it (a receding-horizon loop asks for its re-solves to land before they are needed).
float64 deadline
# Shrinking horizon (fixed final time): the original time step this plan's first state is at,
# 0 = the problem as it is. The nodes re-solve the problem advanced to that step
# (lca_ros.core.shrinking.advance: costs and constraints at their original steps, the steps past
# the final time masked) and warm-start the duals at the same original steps.
uint32 start_step
# The graph this request is for: its launcher's graph_id (a random number it gives every node it
# starts), 0 = none. A solver node with a graph_id serves its own graph's requests first: one of
# them preempts a solve of any other request, and no other request displaces or abandons its own
# (a foreign participant cannot take the graph's place; rclpy hands a subscription no publisher id).
uint64 graph_id
# Per-request tolerance on both squared residuals, 0 = the dual node's tol (a Solve goal's tol).
float64 tol
# Cancel: end solve solve_id now in every layer node (no final Dual follows); nothing else of the
# message is read. The plant sends it for a canceled or aborted goal, so that the next request
# starts at once.
bool cancel
# Constraint tightening (MPC against a plant that is not the model): every state constraint row
# G_i r <= h_i is planned as G_i r <= h_i - margin ||G_i|| (moved inward by this distance) and every
# obstacle grown by it; 0 = the sets as they are. The plant sets it from the model error it measures,
# its state's deviation from the plan's (mpc_margin, lca_ros.core.tighten).
float64 margin
