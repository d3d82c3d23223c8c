# Progress of the AI-MOLE learner after observing one trial.

uint8 PHASE_PROBING = 0   # autonomous excitation search (probe trials)
uint8 PHASE_LEARNING = 1  # norm-optimal ILC updates from the GP model
uint8 PHASE_DONE = 2      # the requested number of trials has been run

std_msgs/Header header

# 0-based index of the trial just observed.
uint32 trial_index

# Name of the reference motion being learned.
string reference_name

# Normalised error norm eps_j = ||r - y_j|| / ||r - y_1|| (dimensionless).
float64 normalized_error

# Needle-tip tracking error in the task plane over the trial (forward kinematics) [mm].
float64 tip_rms_mm
float64 tip_max_mm

# Wall time the learner spent computing the next input [s].
float64 compute_time

# Learner mode (e.g. "paper" or "trust_region") and phase (PHASE_*).
string mode
uint8 phase
