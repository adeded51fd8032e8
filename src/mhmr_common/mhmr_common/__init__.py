"""Pure-Python pieces shared by every mhmr package: the step protocol, seeded
randomness, configuration loading/validation and the public ROS names."""
