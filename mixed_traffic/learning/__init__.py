"""Training learners in the env: the training loop and its run folders (:mod:`.training`),
the paper's reproduction and the supervisor's ablation (:mod:`.reproduce`, ``mixed-traffic
reproduce``) and the figures (:mod:`.plots`)."""
