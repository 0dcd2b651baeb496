# One sample of the learning dataset, paper eq. (12), for the window of N >= 1 consecutive
# transitions x_i -> x_{i+1}, i = k-N+1 .. k (the dataset's sample_window; N = 1: x_k -> x_{k+1}):
#   X = (q, qd, qdd_gramian),   Y = target = mean over the window of M̂(q_i)(qdd_desired_i - qdd_gramian_i) + compensation_i.
# No torque measurement is used: qdd_gramian is reconstructed from (q, q̇) at the window's ends.
# The sample belongs to step k (the last of its window): N = (next_stamp - stamp) / T.

std_msgs/Header header            # stamp = t_{k-N+1}, start of the window
builtin_interfaces/Time next_stamp  # t_{k+1}, its end
string[] name                     # joint names
float64[] q                       # mean of the window's start positions q_i (N = 1: q_k) [rad]
float64[] qd                      # mean of the window's start velocities q̇_i (N = 1: q̇_k) [rad/s]
float64[] qdd_desired             # mean q̈_d commanded over the window [rad/s^2]
float64[] qdd_gramian             # q̈_g, controllability-Gramian estimate of the mean q̈ [rad/s^2]
float64[] compensation            # mean f applied over the window [N m]
float64[] target                  # Y [N m]

bool usable                       # false: reported for completeness, must not be learned
string unusable_reason            # why (e.g. torque saturated over the step)
