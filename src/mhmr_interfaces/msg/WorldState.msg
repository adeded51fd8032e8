# The whole world at the start of a step, before anyone acts.
# Mirrors mhmr_common.protocol.WorldSnapshot. Published on /world/state.

# stamp = simulation time of the step; frame_id = "map".
std_msgs/Header header
# Step index k within the episode (0-based).
uint32 step
# Run (episode) index.
uint32 run
# Name of the terrain, e.g. "flat", "rough", "obstacle_dense".
string terrain
# True when the episode has ended (all POIs done or the step limit reached).
bool done
# Every POI of the episode, done ones included.
Poi[] pois
# Every agent, in agent-index order.
AgentState[] agents
