# One agent (human or robot) as the world sees it at the start of a step.
# Mirrors mhmr_common.protocol.AgentSpec + mhmr_common.protocol.AgentState.

# Kind of agent (index into protocol.KINDS).
uint8 KIND_HUMAN=0
uint8 KIND_UAV=1
uint8 KIND_UGV=2

# What happened to the agent in the step that just ended (protocol.Event).
uint8 EVENT_NONE=0
uint8 EVENT_MOVED=1
uint8 EVENT_WASTED_MOVE=2
uint8 EVENT_WAITED=3
uint8 EVENT_PERFORMING=4
uint8 EVENT_SUCCEEDED=5
uint8 EVENT_FAILED=6
uint8 EVENT_INVALID_PERFORM=7
uint8 EVENT_REFUSED=8
uint8 EVENT_LOST=9

# Stable agent index: humans first, then robots in order.
uint32 index
# ROS namespace of the agent, e.g. "human_1", "uav_1", "ugv_1".
string name
# One of KIND_*.
uint8 kind
# Position in the map frame, metres (z = 0).
geometry_msgs/Point position
# Nominal speed before terrain factors, metres per second.
float64 speed_mps
# Sensing range, metres.
float64 sensing_range_m
# Index of the supervising human (robots only); -1 if none.
int32 supervisor
# True skill per attribute, in ATTRIBUTE_* order of Poi (dimensionless).
float64[3] skills
# POI the agent acted on last step; -1 if none.
int32 target_poi
# POI being performed; -1 if none.
int32 performing_poi
# Steps until the current performance ends.
uint32 busy_steps_left
# True once the world has given up on the agent (missed too many steps).
bool lost
# One of EVENT_*: what happened in the step that just ended.
uint8 last_event
# POI the last event refers to; -1 if none.
int32 last_event_poi
# Distance travelled so far this episode, metres.
float64 distance_m
