# All task outcomes of one step. Published on /world/task_outcomes.

# stamp = simulation time of the step; frame_id = "map".
std_msgs/Header header
# Run (episode) index.
uint32 run
# Step index k whose outcomes these are.
uint32 step
# The outcomes, possibly empty.
TaskOutcome[] outcomes
# Monotonic message counter of the publisher within a run (replay protection).
uint64 sequence
# HMAC-SHA256 over the serialized content; empty when authentication is off.
uint8[] signature
