# Parameters of the mmcgan node, in the layout ROS 2 parameter files use.
#   mmcgan node --ros-args --params-file config/params.yaml
# Every value here is the node's default; change what your robot needs. Paths are
# relative to the directory the node starts in.
/**:
  ros__parameters:
    use_sim_time: false          # true when replaying bags with `--clock`

# `/**/target_area_node` matches the node in any namespace (-r __ns:=/robot2 too);
# a bare `target_area_node` would match it only in the root namespace.
/**/target_area_node:
  ros__parameters:
    models_dir: models           # manifest.json and the safetensors (read at start-up)
    discriminator: ""            # which D of the models: "" the manifest's, or baseline
    areas_file: config/areas.toml
    max_frame_age_s: 0.5         # a depth frame older than this is not captured
    max_joint_age_s: 0.5         # joint states older than this are not used to capture
    max_camera_height_age_s: 2.0 # then the camera height comes from the kinematics
    default_context: The robot is holding the object.
    diagnostics_period_s: 1.0
    capture:
      pan_tolerance_rad: 0.05    # the head this close to an area's capture pose...
      tilt_tolerance_rad: 0.05
      settle_s: 0.1              # ...and still this long captures it
      recapture_period_s: 1.0    # renewed this often while the head stays there
