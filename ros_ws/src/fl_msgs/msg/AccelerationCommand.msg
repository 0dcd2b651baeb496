# Desired joint accelerations q̈_d planned by the MPC on the feedback-linearized arm (paper §4.2).
# The command holds (zero-order hold) from `valid_from` for `valid_for`; the rest of the plan follows
# it, one row per period, for a controller that has no newer plan when this one ends (realtime).

uint8 STATUS_SOLVED=0             # the QP was solved to tolerance
uint8 STATUS_FALLBACK=1           # the QP failed; previous plan shifted by one period
uint8 STATUS_FAILED=2             # no plan available; zero acceleration (hold)
uint8 STATUS_INITIAL=3            # before the first plan: the committed initial input (zero acceleration)

std_msgs/Header header            # stamp = stamp of the JointState the plan was computed from
builtin_interfaces/Time valid_from
builtin_interfaces/Duration valid_for
string[] name                     # joint names
float64[] qdd_desired             # q̈_d over [valid_from, valid_from + valid_for) [rad/s^2]
float64[] qdd_following           # the plan's next rows, row-major (rows x joints): row i holds over
                                  # [valid_from + (i+1) valid_for, valid_from + (i+2) valid_for) [rad/s^2]
float64 solve_time_us             # QP solve time [µs, wall clock]
uint8 status                      # one of STATUS_*
uint32 iterations                 # solver iterations
