# Joint torque command of the feedback-linearization controller, paper eq. (10):
#   effort = effort_nominal + compensation,  effort_nominal = M̂(q) q̈_d + η̂(q, q̇).
# One message answers one sensor_msgs/JointState; all arrays are ordered like `name`.

std_msgs/Header header            # stamp = stamp of the JointState this command answers
string[] name                     # joint names
float64[] effort                  # τ sent to the arm [N m]
float64[] effort_nominal          # M̂ q̈_d + η̂ [N m]
float64[] compensation            # f, the learned model-mismatch torque [N m]
float64[] qdd_desired             # q̈_d used [rad/s^2]

builtin_interfaces/Time acceleration_stamp   # header stamp of the AccelerationCommand used (zero: none yet)
uint64 model_version              # version of the MismatchModel that gave the compensation (0: none yet)
float64 compute_time_us           # state received -> command published [µs, wall clock]
