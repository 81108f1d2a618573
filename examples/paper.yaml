# The paper's settings, for reproducing its comparison: no safety margin (every policy
# plans against the bare danger boundary), the hierarchical policy's two-step escape
# (19) and its switching without hysteresis, the D-optimal objective (12) from G_0 = 0,
# and model (1) as printed (a bank acts one step late: guidance.model paper).
#   sim-autopilot campaign --scenario reference --runs 20 --seed 0 \
#     --policies none,penalty,hierarchical,constrained --config examples/paper.yaml --out DIR
# The constrained policy (ours) keeps its continuous-time constraints and look-ahead
# escape: with margin 0 they are what keeps it out of the danger zones.
guidance:
  model: paper
  margin_m: 0.0
  objective: d-optimal
  hierarchical:
    escape: two-step
    hysteresis_s: 0.0
