# The trust in one agent, as held by the trust server.

# Agent index.
uint32 agent
# Agent name (ROS namespace).
string agent_id
# Task-independent pooled trust in [0, 1].
float64 trust
# Pooled trust per task type, index attribute*3 + (complexity-1), each in [0, 1].
float64[9] pooled_by_task
# Number of outcomes of this agent observed directly.
uint32 direct_observations
# Names of model-specific facets (e.g. "ability", "integrity"), parallel to facets.
string[] facet_names
# Values of the model-specific facets, parallel to facet_names.
float64[] facets
