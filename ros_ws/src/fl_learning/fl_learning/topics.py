"""Topic names of the graph (the public interface; see docs/architecture.md)."""

JOINT_STATES = '/joint_states'
JOINT_STATES_THROTTLE = '/joint_states_throttle'
TORQUE_COMMAND = '/fl/torque_command'
ACCELERATION_COMMAND = '/fl/acceleration_command'
SAMPLES = '/fl/samples'
MISMATCH_MODEL = '/fl/mismatch_model'
LEARNER_STATUS = '/fl/learner_status'
CONTROLLER_STATUS = '/fl/controller_status'
DATASET_STATUS = '/fl/dataset_status'
REFERENCE = '/fl/reference'
REFERENCE_PREVIEW = '/fl/reference_preview'
REFERENCE_TRAJECTORY = '/fl/reference_trajectory'
GROUND_TRUTH = '/fl_sim/ground_truth'
APPLIED_COMMAND = '/fl_sim/applied_command'
PLANT_STATUS = '/fl_sim/plant_status'
ROBOT_DESCRIPTION = '/robot_description'
CLOCK = '/clock'

GRAPH_TOPICS = (JOINT_STATES, JOINT_STATES_THROTTLE, TORQUE_COMMAND, ACCELERATION_COMMAND,
                SAMPLES, MISMATCH_MODEL, LEARNER_STATUS, CONTROLLER_STATUS, DATASET_STATUS,
                REFERENCE, REFERENCE_PREVIEW, REFERENCE_TRAJECTORY, GROUND_TRUTH, APPLIED_COMMAND,
                PLANT_STATUS, ROBOT_DESCRIPTION, CLOCK)
"""Every topic the graph uses: what the recorder records in an experiment."""
