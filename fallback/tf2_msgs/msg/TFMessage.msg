# A batch of transforms, as on /tf and /tf_static (the message of ROS 2's
# tf2_msgs, same package, name and field, so the same type hash).
geometry_msgs/TransformStamped[] transforms
