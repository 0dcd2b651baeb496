# Simulator ground truth (GroundTruth) of consecutive steps, in step order. Evaluation ONLY.

std_msgs/Header header            # stamp = start of the newest step
fl_msgs/GroundTruth[] steps
