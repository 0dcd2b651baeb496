# Health of the simulated plant, published at about 10 Hz.

std_msgs/Header header
string mode                       # "lockstep" or "realtime"
uint64 steps                      # integration steps done
uint64 commands_received          # TorqueCommand messages received
uint64 commands_rejected          # rejected by validation (never applied)
uint64 commands_late              # realtime: arrived after the step they answered had started
uint64 steps_held                 # steps run on the safe hold command (no valid command)
uint64 steps_saturated            # steps with at least one joint torque saturated
float64 real_time_factor          # sim time / wall time over the last status period
uint64 deadline_misses            # realtime: steps finished after their period had ended
bool holding                      # the safe hold command is being applied now
bool finished                     # run over: duration simulated (lockstep: last state answered)
bool safety_stop                  # the safety monitor braked the arm: commands are not applied
string safety_reason              # why ("" while none)
uint64 steps_braked               # steps held at rest on the brakes
