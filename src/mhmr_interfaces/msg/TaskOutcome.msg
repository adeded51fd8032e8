# The end of one task attempt: who, where, what and how well.
# Mirrors mhmr_common.protocol.TaskOutcome.

# Step index at which the attempt ended.
uint32 step
# Agent index of the performer.
uint32 agent
# Agent name (ROS namespace) of the performer.
string agent_id
# Id of the POI attempted.
uint32 poi_id
# Attribute of the POI (Poi.ATTRIBUTE_*).
uint8 attribute
# Complexity of the POI (Poi.COMPLEXITY_*).
uint8 complexity
# Difficulty of the POI (dimensionless, SPEC section 3).
float64 difficulty
# Performance P in [0, 1].
float64 performance
# True when P >= 0.5.
bool success
# POI position in the map frame, metres (for the observation rule, SPEC section 6).
geometry_msgs/Point position
