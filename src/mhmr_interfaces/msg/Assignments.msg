# All assignments of one step. Published on /allocator/assignments.

# stamp = simulation time of the step; frame_id = "map".
std_msgs/Header header
# Run (episode) index.
uint32 run
# Step index k these assignments are for.
uint32 step
# One assignment per agent.
Assignment[] assignments
