"""What one robot runs on board (:mod:`avtflock.onboard.robot`) and the scenario's parameters
as the records every kernel takes (:mod:`avtflock.onboard.records`, shared with the step loop
of :mod:`avtflock.sim`)."""
