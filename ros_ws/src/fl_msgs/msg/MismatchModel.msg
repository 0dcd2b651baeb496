# A version of the learned mismatch f(q, qd, qdd) of eq. (10), as the controller evaluates it (eq. 13):
#   f(x) = output_scales * sum over terms of mu_t(phi(x)),
#   phi(x) = (x / input_scales, tanh(qd / velocity_feature_width))   (no tanh terms when the width is 0)
# with x = (q, qd, qdd). The learner publishes one version per period; version v has learned from
# the samples of the steps before its window and is meant for the steps [valid_from, valid_from + valid_for)
# (fl_learning.learning): in lockstep the controller waits for the version valid at t_k, in realtime
# it uses the newest it has.

std_msgs/Header header            # stamp = end of the newest step whose sample the version may hold
uint64 version                    # 0, 1, 2, ...
builtin_interfaces/Time valid_from
builtin_interfaces/Duration valid_for
string[] name                     # joint names: the order of q, qd, qdd and of the outputs
uint64 samples_absorbed           # samples the model has learned from
float64[] input_scales            # s_x of (q, qd, qdd), 3 n [rad, rad/s, rad/s^2]
float64[] output_scales           # s_y, n [N m]
float64 velocity_feature_width    # w [rad/s]; 0: no tanh features
fl_msgs/KernelExpansion[] terms   # summed in order (a residual model: its base, then its new part)
