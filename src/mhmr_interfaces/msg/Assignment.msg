# The allocator's answer for one agent at one step.
# Mirrors mhmr_common.protocol.Assignment.

# Agent index.
uint32 agent
# Agent name (ROS namespace).
string agent_id
# POI assigned to the agent; -1 if no task for this agent now.
int32 poi_id
