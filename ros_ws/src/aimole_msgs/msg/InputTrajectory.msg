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
