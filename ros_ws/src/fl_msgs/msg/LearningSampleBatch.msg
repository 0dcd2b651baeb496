# Learning samples (LearningSample, eq. 12) of consecutive steps, in step order: the dataset sends
# them together so that the learner beside the 1 kHz loop takes one message per batch.

std_msgs/Header header            # stamp = the stamp of the newest sample's window end (next_stamp)
fl_msgs/LearningSample[] samples
