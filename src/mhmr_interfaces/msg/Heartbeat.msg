# Liveness signal of a node.

# stamp = wall time when sent; frame_id = "map".
std_msgs/Header header
# Fully qualified name of the sending node.
string node
# Run (episode) index the node is on.
uint32 run
# Last step the node has handled.
uint32 step

# Lifecycle of the sender for this run (readiness gates the lockstep: the world
# starts an episode only when every node is READY for it).
uint8 STATE_STARTING=0   # up, not yet matched with all peers
uint8 STATE_READY=1      # reset for `run`, every publisher matched its subscribers
uint8 STATE_RUNNING=2    # stepping `run`; `step` is the last step handled
uint8 STATE_DONE=3       # finished its last run, about to exit
uint8 state

# Version of the agent contract (docs/agent_contract.md) the sender keeps. The
# world admits an agent only after a READY whose version equals its own; on a
# mismatch it logs one line and ignores that agent's actions.
uint16 contract_version

# Agents only: the agent's message counter (as in AgentAction.sequence) and an
# HMAC-SHA256 with its key over the READY's canonical bytes (docs/agent_contract.md,
# "Keys and signatures"). The world admits an agent only by a READY signed so; other
# nodes leave both empty.
uint64 sequence
uint8[] signature
