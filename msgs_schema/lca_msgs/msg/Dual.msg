# Dual (dual node -> planner/tracker/launcher): scaled ADMM dual variables, residuals and status.

# Stamp and frame of the message.
std_msgs/Header header
# Solve identity, ADMM iteration counter and horizon length N.
uint64 solve_id
uint32 iteration
uint32 horizon
# Reference dimension q and dual of the reference constraint, (N+1)*q values row-major.
uint32 ref_dim
float64[] v
# Input dimension m and dual of a = u, N*m values row-major or empty.
uint32 input_dim
float64[] w
# ADMM penalty parameter.
float64 rho
# Primal and dual residual norms of this iteration.
float64 primal_residual
float64 dual_residual
# Convergence flag and end-of-solve flag.
bool converged
bool finished
# Tracker iterations of this iteration's Trajectory, and the solve's oracle calls so far
# (sum over iterations of 1 + tracker iterations, the paper's count).
uint32 tracker_iterations
uint64 oracle_calls
# Why the solve ended, on its last Dual (converged or finished): converged, max_iters (the
# server's or the request's), stalled, deadline (the request's); empty while it runs.
string stop_reason
