# Trajectory (tracker -> dual/planner): tracked state/input trajectory and its feedback law.

# Stamp and frame of the message.
std_msgs/Header header
# Solve identity, ADMM iteration counter and horizon length N.
uint64 solve_id
uint32 iteration
uint32 horizon
# State dimension n and input dimension m.
uint32 state_dim
uint32 input_dim
# States, (N+1)*n values row-major; inputs, N*m values row-major.
float64[] x
float64[] u
# Gain kind: "lqr_2dof" (linear), "ilqr", or "none" (iteration 0: the initial iterate, gains empty).
string gain_type
# Feedback gains, N*m*n values (K_fb for linear, K_t for iLQR), row-major [t][i][j].
float64[] k_fb
# Feed-forward gain width ff_dim and gains, N*m*ff_dim values (linear only, else empty).
uint32 ff_dim
float64[] k_ff
# Feed-forward offsets nu, N*m values (linear only, else empty).
float64[] nu
# Number of inner tracker iterations spent.
uint32 tracker_iterations
