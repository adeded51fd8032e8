# Control of an episode, sent by the orchestrator to every node.

# Commands.
uint8 COMMAND_RESET=0
uint8 COMMAND_START=1
uint8 COMMAND_STOP=2

# stamp = wall or simulation time of the command; frame_id = "map".
std_msgs/Header header
# One of COMMAND_*.
uint8 command
# Run (episode) index the command is for.
uint32 run
# Seed of the experiment.
uint64 seed
# The resolved configuration as YAML, so every node runs the same config.
string config_yaml
