# What the drive applied (AppliedCommand) over consecutive steps, in step order.

std_msgs/Header header            # stamp = start of the newest step
fl_msgs/AppliedCommand[] steps
