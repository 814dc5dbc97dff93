# How suitable one candidate area is for the instruction (MMC-GAN discriminator).

# Where a metadata value came from.
uint8 SOURCE_CONFIGURED = 0  # written in the areas file with a pre-collected observation
uint8 SOURCE_MEASURED = 1    # read from a topic (camera height) or the joint states (angle)
uint8 SOURCE_DERIVED = 2     # camera height from arm_lift_joint and head_tilt_joint (HSR kinematics)
uint8 SOURCE_ESTIMATED = 3   # target height from a plane fitted to the depth image

string area_id
string furniture
# p(A1) .. p(A4): A1 very likely .. A4 very unlikely; they sum to 1.
float32[4] probabilities
# p(A1) + p(A2), the score areas are ranked by.
float32 binarised_score
# 1 .. 4 for A1 .. A4 (the most probable class).
uint8 predicted_class
# 1 = best.
uint32 rank
# Header stamp of the depth frame the area's features came from (zero for a
# pre-collected observation whose time is unknown).
builtin_interfaces/Time observation_stamp
bool live_capture
float64 camera_height
uint8 camera_height_source
float64 target_height
uint8 target_height_source
float64 camera_angle
uint8 camera_angle_source
