"""The policies: the classical laws (:mod:`.baselines`), residual corrections of a law
(:mod:`.residual`), the exported MLP policy file (:mod:`.mlp`) and trained agents loaded as
policies (:mod:`.agents`)."""
