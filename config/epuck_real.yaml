# controller_node on a real e-puck driven by epuck_ros2 (its driver and camera nodes):
#
#   ros2 launch tmaze tmaze.launch.py robot:=real genome_file:=best.npy [namespace:=/epuck]
#   ros2 run tmaze controller_node --ros-args --params-file config/epuck_real.yaml \
#       -r camera/image_raw:=image_raw -p genome_file:=best.npy
#
# The driver publishes ps0..ps7 (Range), imu (Imu) every 64 ms and takes cmd_vel (Twist), the
# names the controller uses; its camera publishes image_raw (rgb8 640x480, 10 Hz, only while
# someone subscribes), hence the one remap (ROS 2 parameter files cannot carry remaps; the
# launch file applies it with robot:=real). The driver has no cmd_vel watchdog: the controller
# sends a zero Twist when its inputs are older than input_timeout, and when it shuts down.
#
# The key matches a node named tmaze_controller in any namespace (`namespace:=/epuck`,
# `-r __ns:=/epuck`): a plain `tmaze_controller:` would match only the one in the root namespace,
# and a namespaced controller would stay in lockstep on wheel_velocities without a word.
/**/tmaze_controller:
  ros__parameters:
    lockstep: false           # the robot's sensors are not stamped together
    command_interface: cmd_vel
    wheel_radius: 0.02        # m, the driver's defaults
    wheel_distance: 0.05685
    input_timeout: 0.5        # s, as diff_drive_controller's cmd_vel timeout
    use_sim_time: false
