# One agent's view of step k: everything its Q-learning reads, and nothing of
# the rest of the team (SPEC section 4).
#
# Published by the allocator on /<agent_id>/view once per step, right after
# /allocator/assignments k, to that agent alone (transient_local, depth 1, so a
# restarted agent gets its latest view at once). The full team picture stays
# on /world/state, /trust/state and /allocator/assignments for everyone else.

std_msgs/Header header       # stamp = sim time of step k; frame_id "map"
uint32 run                   # episode index
uint32 step                  # k
AgentState agent             # this agent as the world sees it at the start of step k
int32 poi_id                 # the POI assigned to it for step k, -1 = none
bool has_target              # poi_id names a POI of this episode (then target is that POI)
Poi target                   # the assigned POI as the world sees it at step k (when has_target)
float64 trust                # [0, 1] own pooled trust for the target's attribute and complexity; with no open target, own task-independent trust
uint8 reward_complexity      # complexity (1..3) of the POI of agent.last_event (the success reward scales with it); 1 if none
