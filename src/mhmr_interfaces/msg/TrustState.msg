# The trust table after folding in the outcomes of a step. Published on /trust/state.

# stamp = simulation time of the step; frame_id = "map".
std_msgs/Header header
# Run (episode) index.
uint32 run
# Step index whose outcomes have been folded in (trust "as of" this step).
uint32 step
# Name of the trust model, e.g. "ect", "notrust".
string model
# One estimate per agent, in agent-index order.
TrustEstimate[] estimates
