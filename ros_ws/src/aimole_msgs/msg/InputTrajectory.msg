# Feedforward input trajectory u_j for one trial, produced by the AI-MOLE learner.
#
# Layout: data is time-major, data[n * R + r] = u_r(n) for sample n = 0..N-1 and input
# channel r = 0..R-1, where R = len(input_names) and N = num_samples. Receivers must check
# len(data) == num_samples * len(input_names).

std_msgs/Header header

# 0-based index of the trial (within the current reference) this input is meant for.
uint32 trial_index

# Name of the reference motion being learned (as in TrialResult.reference_name).
string reference_name

# Joint names, one per input channel, in the order of the columns of data.
string[] input_names

# Sample time of the trajectory [s]; each sample is held for one sample time (zero-order hold).
float64 sample_time

# Number of time samples N.
uint32 num_samples

# Joint torques [N m], flat, time-major (see layout above).
float64[] data

# Learner mode that produced this input (e.g. "paper" or "trust_region").
string mode

# Learner phase that produced it (one of LearningProgress.PHASE_*).
uint8 phase

# Feedback law of the trial (time-varying LQR around the feedforward, aimole_core.FeedbackLaw).
# All five fields empty: feedforward only, data is applied as it is. Otherwise the node that
# streams the torques applies at every sample n, from the state x(n) it has just received:
#
#   u(n) = clip(data(n) + clip(-K_n (x(n) - x_pred(n)), lo(n), hi(n)), -torque_limits, torque_limits)
#
# with lo(n) = min(0, a(n) - data(n)) - c and hi(n) = max(0, a(n) - data(n)) + c (a the fallback
# input, c the correction limit; without a fallback lo = -c, hi = c; without a limit unbounded),
# and records u in TrialResult.input. M = len(feedback_state_names); a receiver checks
# len(feedback_gains) == N * R * M, len(feedback_states) == (N + 1) * M,
# len(feedback_correction_limit) in (0, R) and len(feedback_fallback) in (0, N * R), and
# matches states and inputs by name.

# State variable names, the columns of K_n and of x_pred (e.g. joint1_position, joint1_velocity).
string[] feedback_state_names

# Gains K_n, flat: feedback_gains[(n * R + r) * M + m] = K_n[r, m] (N m per state unit: rad, rad/s).
float64[] feedback_gains

# The predicted state trajectory x_pred the law regulates to, flat time-major, N + 1 samples
# (feedback_states[n * M + m] = x_pred_m(n); x_pred(0) is the predicted start).
float64[] feedback_states

# Largest feedback correction |u(n) - data(n)| per input channel c_r [N m], in the order of
# input_names; empty: the correction is bounded by the torque limits only.
float64[] feedback_correction_limit

# Fallback input a(n) [N m], flat, time-major like data: an input the correction may always move
# the torque back to (the learner's verified input, beyond the limit c); empty: none.
float64[] feedback_fallback
