"""Training: the co-imitation loop and what it is made of.

:class:`~coil.train.problem.Problem` builds the imitation problem (environments, features,
demonstrations, rewarder, optimiser) from a config; :class:`~coil.train.loop.CoImitation` runs
it (blocks of episodes per body, SAC and rewarder updates, the optimiser's history);
:mod:`callbacks` are the loop's observers (files, checkpoints, progress); :mod:`compiled_step`
is the fused, compiled learning step; :mod:`probes` scores candidate bodies with the current
policy; :mod:`sweep` plans and executes many runs.
"""
