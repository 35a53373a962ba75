# Reference (planner -> tracker): target trajectory r and optional input reference a for one ADMM iteration.

# Stamp and frame of the message.
std_msgs/Header header
# Solve identity and ADMM iteration counter.
uint64 solve_id
uint32 iteration
# Horizon length N and reference dimension q.
uint32 horizon
uint32 ref_dim
# State reference, (N+1)*q values, row-major (time index major).
float64[] r
# Input reference dimension m (0 when there is no input reference) and a, N*m values row-major or empty.
uint32 input_dim
float64[] a
# ADMM penalty parameter.
float64 rho
