# What one agent does in one step. Mirrors mhmr_common.protocol.AgentAction.
# Published on /<agent>/action.

# Action kinds (protocol.ActionKind).
uint8 ACTION_MOVE=0
uint8 ACTION_PERFORM=1
uint8 ACTION_WAIT=2

# stamp = simulation time of the step; frame_id = "map".
std_msgs/Header header
# Run (episode) index.
uint32 run
# Step index k this action is for.
uint32 step
# Agent index of the actor.
uint32 agent
# Agent name (ROS namespace), e.g. "uav_1".
string agent_id
# One of ACTION_*.
uint8 action
# POI acted on (target of MOVE or PERFORM); -1 if none.
int32 poi_id
# True for a PERFORM that should_attempt_task overrode (action is then ACTION_WAIT).
bool refused
# Per-agent message counter within a run, strictly increasing over every signed
# message of this agent (actions, READY heartbeats, should_attempt_task requests);
# the world rejects one it has seen, or one older than its replay window.
uint64 sequence
# HMAC-SHA256 with the agent's key over the canonical bytes of this action
# (docs/agent_contract.md, "Keys and signatures"); 32 bytes. Empty = unsigned: dropped.
uint8[] signature
