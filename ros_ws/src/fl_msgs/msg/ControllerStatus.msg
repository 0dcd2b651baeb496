# Health of the FL controller, published at about 10 Hz.

std_msgs/Header header
string mode                       # "lockstep" or "realtime"
bool compensation_enabled         # f is added to the torque
uint64 commands_published         # TorqueCommand messages sent
uint64 commands_on_ended_plan     # realtime: of those, computed from a following row of an
                                  # acceleration command whose period had ended (the MPC late,
                                  # within max_plan_age)
uint64 states_without_plan        # realtime: states left unanswered, no acceleration command
                                  # begun with a row for them within max_plan_age
uint64 model_version              # mismatch model version of the last command (0: none yet)
uint64 model_versions_received    # MismatchModel messages accepted
uint32 model_points               # kernel points of that version (its cost per command)
float64 predict_time_us           # last evaluation of f [µs]
float64 predict_time_us_p99       # over the last status period [µs]
uint64 inputs_rejected            # states, accelerations and models refused by validation
string last_rejection             # reason of the most recent rejection ("" if none)
uint64 commands_replaced          # commands whose torque was not finite or beyond 10x the effort
                                  # limits: sent without the compensation, or as nominal gravity
