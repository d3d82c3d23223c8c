# Result of one trial: the input actually applied and the state trajectory measured.
#
# Layout (time-major):
#   input[n * R + r]  = u_r(n),  n = 0..N-1,   R = len(input_names)
#   states[n * M + m] = x_m(n),  n = 0..N,     M = len(state_names); states[0..M-1] is the
#                                               initial state measured before the first input.
# Receivers must check len(input) == N * R and len(states) == (N + 1) * M.

std_msgs/Header header

# 0-based index of the trial within the current reference.
uint32 trial_index

# Name of the reference motion tracked in this trial.
string reference_name

# Sample time [s].
float64 sample_time

# Number of input samples N (the state trajectory has N + 1 samples).
uint32 num_samples

# Joint names of the input channels, in the order of the columns of input.
string[] input_names

# Applied joint torques [N m], flat, time-major: the torques commanded at each sample (with a
# feedback law, InputTrajectory.data plus the feedback correction, clipped to the torque limits).
float64[] input

# State variable names, e.g. [joint1_position, joint2_position, joint1_velocity, joint2_velocity].
string[] state_names

# Measured states (positions [rad], velocities [rad/s]), flat, time-major, N + 1 samples.
float64[] states

# True if the trial was ended early for safety; the trajectories then hold what was applied and
# measured up to the abort, padded as documented in abort_reason, and must not be learned from.
bool aborted

# Human-readable reason for the abort (empty if not aborted).
string abort_reason
