# What the arm's drive did over one step [t_k, t_{k+1}), as a robot driver reports it (KUKA FRI, for
# instance, echoes the measured position and the commanded torque of every cycle): the command it
# applied, the state it measured at the step's start and end, and the torque it applied. Not ground
# truth: the measurements are the /joint_states ones. Each step is one whole transition, so the
# dataset node learns from these batches alone, beside the loop (no per-step message reaches it).

std_msgs/Header header            # stamp = t_k, the start of the step
string[] name                     # joint names: the order of every array
builtin_interfaces/Time command_stamp  # header stamp of the TorqueCommand applied (unset when hold)
bool hold                         # no controller command applied: the plant's safe hold command
bool fresh                        # the command answers the state at t_k (always true in lockstep)
bool saturated                    # at least one joint torque was clipped at its effort limit
float64[] position                # q_k measured at t_k [rad] (/joint_states at t_k)
float64[] velocity                # qd_k [rad/s]
float64[] position_next           # q_{k+1} measured at t_{k+1} [rad]
float64[] velocity_next           # qd_{k+1} [rad/s]
float64[] qdd_desired             # the applied command's qdd_d [rad/s^2] (zeros when hold)
float64[] compensation            # its f [N m] (zeros when hold)
float64[] effort                  # the torque applied over the step, after clipping [N m]
