# PlantState (plant -> graph): measured state of the simulated plant after one control step.

# Stamp and frame of the message.
std_msgs/Header header
# Solve identity, plant step counter and simulation time in seconds.
uint64 solve_id
uint32 step
float64 time
# State dimension n and input dimension m.
uint32 state_dim
uint32 input_dim
# Current state, n values; applied input, m values.
float64[] x
float64[] u
# Distance to the reference and constraint-violation flag.
float64 tracking_error
bool constraint_violated
