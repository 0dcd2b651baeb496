# Health of the dataset node, published at about 10 Hz.

std_msgs/Header header
uint64 transitions                # complete transitions x_k -> x_{k+1} paired with their command
uint64 samples_published          # LearningSample messages sent (usable or not), in batches
uint64 samples_unusable           # of these, marked unusable (saturated, hold command)
uint64 inputs_rejected            # incoming messages refused by validation
string[] drop_reasons             # why parts were dropped or samples unusable ...
uint64[] drop_counts              # ... and how often
float64 estimate_time_us          # Gramian + target computation, last sample [µs]
uint64 states_received            # valid JointState messages taken
uint64 commands_received          # valid TorqueCommand messages taken
uint64 applied_received           # valid applied steps taken (of AppliedCommandBatch messages)
