# Health of the dataset node, published at about 10 Hz.

std_msgs/Header header
uint64 transitions                # transitions x_k -> x_{k+1} received (applied steps)
uint64 samples_published          # LearningSample messages sent (usable or not), in batches
uint64 samples_unusable           # of these, marked unusable (saturated, hold command)
uint64 inputs_rejected            # incoming messages refused by validation
string[] drop_reasons             # why transitions were unusable ...
uint64[] drop_counts              # ... and how often
float64 estimate_time_us          # Gramian + target computation, last sample [µs]
