# Metrics of one finished episode (SPEC section 5). Published on /episode/metrics.

# stamp = simulation time at the end of the episode; frame_id = "map".
std_msgs/Header header
# Run (episode) index.
uint32 run
# Seed of the experiment.
uint64 seed
# Name of the trust model, e.g. "ect".
string model
# Name of the team, e.g. "5h5r".
string team
# Name of the terrain, e.g. "flat".
string terrain

# Fraction of POIs completed successfully, in [0, 1].
float64 success_rate
# Mean time from episode start to task completion, seconds.
float64 mean_completion_time_s
# Standard deviation of the completion time, seconds.
float64 std_completion_time_s
# Success rate over simple POIs, in [0, 1].
float64 success_rate_simple
# Success rate over medium POIs, in [0, 1].
float64 success_rate_medium
# Success rate over complex POIs, in [0, 1].
float64 success_rate_complex
# Fraction of attempts that failed, in [0, 1].
float64 error_rate
# Fraction of agent-steps spent moving to or performing tasks, in [0, 1].
float64 agent_utilization
# Tasks completed per metre travelled, 1/m.
float64 allocation_efficiency
# Tasks completed per step.
float64 throughput
# Total distance travelled by all agents, metres.
float64 total_distance_m
# Distance travelled per completed task, metres.
float64 distance_per_task_m
# Number of same-layer collisions.
float64 collisions
# Collisions per step.
float64 collisions_per_step
# Number of steps the episode lasted.
float64 steps
# Number of PERFORMs that should_attempt_task overrode.
float64 trust_overrides
# Number of tasks completed successfully.
float64 tasks_completed
# Number of task attempts that ended.
float64 attempts
# Number of task attempts that failed.
float64 failed_attempts

# Trust against the truth (docs/metrics.md); NaN where undefined.
# Mean |final pooled trust - observed success rate| over (agent, attribute) pairs with attempts,
# weighted by attempts, in [0, 1].
float64 trust_calibration_error
# Spearman correlation, across (agent, attribute), of final pooled trust and true skill, in [-1, 1];
# NaN when either is constant (e.g. NoTrust).
float64 trust_skill_rank_corr
# Fraction of trust updates (outcomes that changed the pooled trust in the acting agent on that
# task) that raised it, in [0, 1]; NaN when trust never changed.
float64 trust_rise_fraction
# Mean over agents of final minus initial task-independent pooled trust, in [-1, 1].
float64 trust_change
# Number of outcomes that changed the pooled trust in the acting agent on that task.
float64 trust_updates
