# Trust server (SPEC section 6).
trust:
  model: notrust   # notrust | monir | xu_dudek | guo_yang | ali_et_al | guo_et_al | ect | a plugin's (mhmr models)
  # default: only models with their own should_attempt (ECT) can refuse;
  # all: every model also gates PERFORM on a trust threshold, for a fairer comparison.
  gate: default
  gate_threshold: 0.4        # threshold of the generic gate (gate: all)
