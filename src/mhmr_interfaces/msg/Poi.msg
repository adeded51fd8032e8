# A point of interest (a task) in the world. Mirrors mhmr_common.protocol.Poi.
# Done POIs stay in the list, marked done.

# Attribute of the task: which skill it needs (index into protocol.ATTRIBUTES).
uint8 ATTRIBUTE_SURVIVOR=0
uint8 ATTRIBUTE_HAZARD=1
uint8 ATTRIBUTE_RESOURCE=2

# Complexity of the task (protocol.COMPLEXITIES).
uint8 COMPLEXITY_SIMPLE=1
uint8 COMPLEXITY_MEDIUM=2
uint8 COMPLEXITY_COMPLEX=3

# Stable id of the POI within an episode.
uint32 id
# Position of the POI in the map frame, metres (z = 0).
geometry_msgs/Point position
# One of ATTRIBUTE_*.
uint8 attribute
# One of COMPLEXITY_*.
uint8 complexity
# Skill needed for an even chance of success (dimensionless, SPEC section 3).
float64 difficulty
# True once the task has been completed successfully.
bool done
# Index of the agent performing it right now; -1 if none.
int32 performer
