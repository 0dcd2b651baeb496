# State of the online learner (the learner node, beside the control path), published at about 10 Hz.

std_msgs/Header header
uint64 samples_received           # LearningSample messages received (in batches)
uint64 samples_rejected           # of these, rejected by validation or by the GP
uint32 active_set_size            # points held by the GP (per joint, shared inputs)
float64 predict_time_us           # one evaluation of the newest version's mean, as the controller pays it [µs]
float64 update_time_us            # last sample update, all joints [µs]

string model                      # "sparse" or "exact"
bool learning_enabled             # samples are absorbed
uint32 active_set_capacity        # maximum active-set size (0: unbounded)
uint64 samples_absorbed           # samples that changed the GP posterior
uint32 hyperparameter_fits        # completed marginal-likelihood fits
float64 predict_time_us_p99       # over the last status period [µs]
float64 update_time_us_p99        # over the last status period [µs]
string[] name                     # joint names
float64[] residual_rms            # RMS of (Y - f̂(X)) on fresh samples, before absorbing them, last period [N m]
float64[] target_rms              # RMS of Y over the same samples [N m]
uint64 inputs_rejected            # sample batches refused by validation
string last_rejection             # reason of the most recent rejection ("" if none)
uint64 model_version              # newest MismatchModel version published
